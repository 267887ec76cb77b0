"""CasADi + IPOPT reference of the NMPC's optimal control problem (multiple shooting), for the benchmark and tests.

The same OCP as ``nova._core.control.Nmpc`` (see docs/control.md): RK4 with N intervals, stage cost
‖x − x̄‖²_Qx + ‖u − ū‖²_Qu + Q_o (v_y^B)², terminal cost without the input term, u boxes, HOCBF rows
c = ḧ + 2λḣ + λ²h ≥ −s of the points s_i + w_i t_k with slacks s ≥ 0 weighted ρ·s (exact L1), and the tilt limit
e_zᵀR(q)e_z ≥ cos(tilt_max) when one is set. The velocity / rate boxes and the tilt are hard here (the native
solver keeps them soft with a large L1 weight so its QP is always feasible; they coincide whenever the limits
can be met, which is always the case in the benchmark). casadi is an optional dependency (test extras).
"""

from __future__ import annotations

import time
from typing import Optional

import numpy as np


def _require_casadi():
    try:
        import casadi  # noqa: F401
    except ImportError as exc:  # pragma: no cover - exercised only without the test extras
        raise ImportError("the IPOPT reference needs casadi: pip install casadi (part of nova's [test] extras)") from exc
    import casadi

    return casadi


class IpoptReference:
    """The OCP for fixed settings and K obstacle points, built once; :meth:`solve` per initial state."""

    def __init__(self, settings, n_obstacles: int, tol: float = 1e-10, max_iter: int = 500):
        ca = _require_casadi()
        s, P = settings, settings.model
        N, dt, K = s.horizon, s.dt, n_obstacles
        self.N, self.K = N, K
        x = ca.SX.sym("x", 13)
        u = ca.SX.sym("u", 4)
        f = self._dynamics(ca, x, u, P)
        F = ca.Function("f", [x, u], [f])
        k1 = F(x, u)
        k2 = F(x + dt / 2 * k1, u)
        k3 = F(x + dt / 2 * k2, u)
        k4 = F(x + dt * k3, u)
        rk4 = ca.Function("rk4", [x, u], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])

        X = ca.SX.sym("X", 13, N + 1)
        U = ca.SX.sym("U", 4, N)
        S = ca.SX.sym("S", max(K, 1), N) if K > 0 else ca.SX.sym("S", 0, N)
        x0 = ca.SX.sym("x0", 13)
        Xr = ca.SX.sym("Xr", 13, N + 1)
        Obs = ca.SX.sym("Obs", 3, max(K, 1))
        Vel = ca.SX.sym("Vel", 3, max(K, 1))
        ubar = np.asarray(self._ubar(s))
        Qx, Qu, Qo = np.asarray(s.Qx), np.asarray(s.Qu), s.Q_orbit

        def vyB(xx):
            w, qx, qy, qz = xx[6], xx[7], xx[8], xx[9]
            c = ca.vertcat(2 * (qx * qy - w * qz), w * w - qx * qx + qy * qy - qz * qz, 2 * (qy * qz + w * qx))
            c = c / ca.sumsqr(xx[6:10])
            return ca.dot(c, xx[3:6])

        J = 0
        g, lbg, ubg = [X[:, 0] - x0], [0.0] * 13, [0.0] * 13
        lam, rad = s.cbf_lambda, s.cbf_radius
        for k in range(N):
            e = X[:, k] - Xr[:, k]
            J += ca.dot(Qx * e, e) + ca.dot(Qu * (U[:, k] - ubar), U[:, k] - ubar) + Qo * vyB(X[:, k]) ** 2
            g.append(X[:, k + 1] - rk4(X[:, k], U[:, k]))
            lbg += [0.0] * 13
            ubg += [0.0] * 13
            for i in range(K):
                c = self._hocbf(ca, X[:, k], U[:, k], Obs[:, i] + k * dt * Vel[:, i], P, lam, rad, Vel[:, i])
                g.append(c + S[i, k])
                lbg.append(0.0)
                ubg.append(np.inf)
                J += s.slack_weight * S[i, k]
        e = X[:, N] - Xr[:, N]
        J += ca.dot(Qx * e, e) + Qo * vyB(X[:, N]) ** 2
        if s.tilt_max < np.pi:
            for k in range(1, N + 1):
                w, qx, qy = X[6, k], X[7, k], X[8, k]
                g.append((1 - 2 * (qx * qx + qy * qy) / ca.sumsqr(X[6:10, k])) - np.cos(s.tilt_max))
                lbg.append(0.0)
                ubg.append(np.inf)

        z = ca.vertcat(ca.vec(X), ca.vec(U), ca.vec(S))
        p = ca.vertcat(x0, ca.vec(Xr), ca.vec(Obs), ca.vec(Vel))
        nlp = {"x": z, "p": p, "f": J, "g": ca.vertcat(*g)}
        opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": tol,
                "ipopt.max_iter": max_iter}
        self._solver = ca.nlpsol("ocp", "ipopt", nlp, opts)
        self._lbg, self._ubg = np.array(lbg), np.array(ubg)
        inf = np.inf
        lbx_X = np.full((13, N + 1), -inf)
        ubx_X = np.full((13, N + 1), inf)
        for idx in (3, 4, 5):
            lbx_X[idx, 1:], ubx_X[idx, 1:] = -s.v_max, s.v_max
        for idx in (10, 11, 12):
            lbx_X[idx, 1:], ubx_X[idx, 1:] = -s.omega_max, s.omega_max
        lbx_U = np.full((4, N), P.u_min)
        ubx_U = np.full((4, N), P.u_max)
        self._lbx = np.concatenate([lbx_X.ravel(order="F"), lbx_U.ravel(order="F"), np.zeros(K * N)])
        self._ubx = np.concatenate([ubx_X.ravel(order="F"), ubx_U.ravel(order="F"), np.full(K * N, inf)])
        self._z0: Optional[np.ndarray] = None
        self.last_time_us = float("nan")
        self.last_status = ""

    @staticmethod
    def _ubar(s):
        return [s.model.hover_input] * 4 if s.u_ref == "hover" else [0.0] * 4

    @staticmethod
    def _dynamics(ca, x, u, P):
        w, qx, qy, qz = x[6], x[7], x[8], x[9]
        om = x[10:13]
        r = ca.vertcat(2 * (qx * qz + w * qy), 2 * (qy * qz - w * qx), w * w - qx * qx - qy * qy + qz * qz)
        r = r / ca.sumsqr(x[6:10])
        tau = P.k_tau * ca.sumsqr(u)
        acc = r * tau / P.mass - ca.vertcat(0, 0, P.gravity)
        qdot = 0.5 * ca.vertcat(
            -qx * om[0] - qy * om[1] - qz * om[2],
            w * om[0] + qy * om[2] - qz * om[1],
            w * om[1] - qx * om[2] + qz * om[0],
            w * om[2] + qx * om[1] - qy * om[0],
        )
        a = P.arm_length * np.sqrt(0.5) * P.k_tau
        u2 = u * u
        mu = ca.vertcat(
            a * (-u2[0] + u2[1] + u2[2] - u2[3]),
            a * (-u2[0] + u2[1] - u2[2] + u2[3]),
            P.k_mu * (-u2[0] - u2[1] + u2[2] + u2[3]),
        )
        I = np.asarray(P.inertia)
        Jw = ca.vertcat(I[0] * om[0], I[1] * om[1], I[2] * om[2])
        wdot = (mu - ca.cross(om, Jw)) / ca.DM(I)
        return ca.vertcat(x[3:6], acc, qdot, wdot)

    @staticmethod
    def _hocbf(ca, x, u, s_T, P, lam, rad, w_T=None):
        e = s_T - x[0:3]
        v = x[3:6] if w_T is None else x[3:6] - w_T
        w, qx, qy, qz = x[6], x[7], x[8], x[9]
        r = ca.vertcat(2 * (qx * qz + w * qy), 2 * (qy * qz - w * qx), w * w - qx * qx - qy * qy + qz * qz)
        r = r / ca.sumsqr(x[6:10])
        a = r * P.k_tau * ca.sumsqr(u) / P.mass - ca.vertcat(0, 0, P.gravity)
        h = ca.sumsqr(e) - rad * rad
        hd = -2 * ca.dot(e, v)
        hdd = 2 * ca.sumsqr(v) - 2 * ca.dot(e, a)
        return hdd + 2 * lam * hd + lam * lam * h

    def solve(self, x0, reference, obstacles_T=None, X_init=None, U_init=None, obstacle_velocities_T=None):
        """Solve to convergence. Returns (X (N+1, 13), U (N, 4), success). Times the IPOPT call in
        ``last_time_us``. Without X_init/U_init it starts from the previous solution (or x0 held, hover input).
        obstacle_velocities_T: (K, 3) velocities of the points in T (None: static)."""
        N, K = self.N, self.K
        ref = np.asarray(reference, dtype=float)
        if ref.ndim == 1:
            ref = np.tile(ref, (N + 1, 1))
        obs = np.zeros((max(K, 1), 3)) if obstacles_T is None or K == 0 else np.asarray(obstacles_T, float)
        if K > 0 and obs.shape != (K, 3):
            raise ValueError(f"obstacles_T must have shape ({K}, 3), got {obs.shape}")
        vel = np.zeros((max(K, 1), 3))
        if obstacle_velocities_T is not None and K > 0:
            vel = np.broadcast_to(np.asarray(obstacle_velocities_T, float), (K, 3))
        p = np.concatenate([np.asarray(x0, float), ref.T.ravel(order="F"), obs.T.ravel(order="F"),
                            vel.T.ravel(order="F")])
        if X_init is not None and U_init is not None:
            z0 = np.concatenate([np.asarray(X_init).T.ravel(order="F"), np.asarray(U_init).T.ravel(order="F"),
                                 np.zeros(K * N)])
        elif self._z0 is not None:
            z0 = self._z0
        else:
            z0 = np.concatenate([np.tile(x0, N + 1), np.full(4 * N, 4.0), np.zeros(K * N)])
        t0 = time.perf_counter()
        sol = self._solver(x0=z0, p=p, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg, ubg=self._ubg)
        self.last_time_us = (time.perf_counter() - t0) * 1e6
        stats = self._solver.stats()
        self.last_status = stats.get("return_status", "")
        z = np.asarray(sol["x"]).ravel()
        self._z0 = z
        X = z[: 13 * (N + 1)].reshape((N + 1, 13))
        U = z[13 * (N + 1): 13 * (N + 1) + 4 * N].reshape((N, 4))
        return X, U, bool(stats.get("success", False))
