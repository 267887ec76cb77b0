"""The simulator's per-sample fast paths compute exactly what their plain numpy formulations compute
(docs/performance.md): the world-velocity IMU prediction, the simulated IMU, and the runner's ground-truth identity
of a detection. Each test replays seeded random inputs through the optimised code and a reference written here the
plain way, and asserts bit-for-bit equality (plus the prediction against F P Fᵀ + Q as a 6 × 6 product)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from nova.estimation.world_velocity import WorldVelocityFilter, WorldVelocitySettings
from nova.rotations import quat_mul, rotation_matrix

# -- world-velocity prediction -------------------------------------------------------------------------------------


class _PlainPredict:
    """WorldVelocityFilter.predict as first written (with the tilt-bias state, issue 15, and the ground's slope
    beside it when the settings have one): numpy arrays throughout."""

    def __init__(self, s: WorldVelocitySettings) -> None:
        self.s = s
        self.ng = 2 if s.ground_plane_bias_std is not None else 0
        self.x = np.zeros(8 + self.ng)
        self.P = np.diag([s.init_velocity_std ** 2] * 3 + [s.init_bias_std ** 2] * 3 + [s.tilt_bias_std ** 2] * 2
                         + [(s.ground_plane_bias_std or 0.0) ** 2] * self.ng)
        self.t = None
        self.V = np.zeros(3)
        self.q_g = np.array([1.0, 0.0, 0.0, 0.0])
        self.hist: deque = deque(maxlen=max(8, int(s.history_s * 400)))

    def predict(self, t, f, w, q, b_a=None, b_g=None):
        f, w, q = (np.asarray(v, dtype=float) for v in (f, w, q))
        if not (math.isfinite(t) and np.all(np.isfinite(f)) and np.all(np.isfinite(w)) and np.all(np.isfinite(q))):
            return
        if b_a is not None and np.all(np.isfinite(b_a)):
            f = f - np.asarray(b_a, dtype=float)
        if b_g is not None and np.all(np.isfinite(b_g)):
            w = w - np.asarray(b_g, dtype=float)
        R = rotation_matrix(q / np.linalg.norm(q))
        a_T = R @ (f - self.x[3:6]) + np.array([0.0, 0.0, -9.81]) - np.array([self.x[6], self.x[7], 0.0])
        if self.t is None:
            self.t = t
            self.hist.append((t, self.V.copy(), a_T, self.q_g.copy(), w))
            return
        dt = t - self.t
        if not (0.0 < dt < 1.0):
            if dt >= 1.0:
                self.P[:3, :3] += np.eye(3) * self.s.accel_noise ** 2 * dt
                self.t = t
                self.hist.clear()
                self.hist.append((t, self.V.copy(), a_T, self.q_g.copy(), w))
            return
        self.x[:3] += a_T * dt
        P = self.P
        B = np.hstack([-R * dt, np.array([[-dt, 0.0], [0.0, -dt], [0.0, 0.0]]), np.zeros((3, self.ng))])
        Pvv, Pvb, Pbb = P[:3, :3], P[:3, 3:], P[3:, 3:]
        Pvb_new = Pvb + B @ Pbb
        Pvv_new = Pvv + B @ Pvb.T + Pvb @ B.T + B @ Pbb @ B.T
        phi = math.exp(-dt / self.s.tilt_bias_tau_s)
        phi_g = math.exp(-dt / self.s.ground_plane_bias_tau_s)
        Phi = np.diag([1.0, 1.0, 1.0, phi, phi] + [phi_g] * self.ng)
        Q_b = np.diag([self.s.bias_walk ** 2 * dt] * 3 + [self.s.tilt_bias_std ** 2 * (1.0 - phi * phi)] * 2
                      + [(self.s.ground_plane_bias_std or 0.0) ** 2 * (1.0 - phi_g * phi_g)] * self.ng)
        P[:3, :3] = Pvv_new + np.eye(3) * (self.s.accel_noise ** 2 * dt)
        P[:3, 3:] = Pvb_new @ Phi
        P[3:, :3] = (Pvb_new @ Phi).T
        P[3:, 3:] = Phi @ (Pbb + np.diag([self.s.bias_walk ** 2 * dt] * 3 + [0.0] * (2 + self.ng))) @ Phi \
            + Q_b * np.diag([0.0] * 3 + [1.0] * (2 + self.ng))
        self.x[6:] = self.x[6:] * np.diag(Phi)[3:]
        self.V = self.V + a_T * dt
        r = w * dt
        a = float(np.linalg.norm(r))
        e = (np.array([1.0, *(0.5 * r)]) if a < 1e-12
             else np.array([math.cos(a / 2), *(math.sin(a / 2) / a * r)]))
        self.q_g = quat_mul(self.q_g, e)
        self.t = t
        self.hist.append((t, self.V.copy(), a_T, self.q_g.copy(), w))


def _imu_stream(seed: int, n: int = 600):
    rng = np.random.default_rng(seed)
    t = 0.0
    for k in range(n):
        t += 0.005 if k % 150 else rng.choice([0.005, 0.0, -0.001, 1.5])  # duplicates, reversals, a long gap
        q = rng.normal(size=4)
        if k % 37 == 0:
            q = np.array([1.0, 0.0, 0.0, 0.0])
        f = rng.normal([0.0, 0.0, 9.81], 2.0)
        w = rng.normal(0.0, 0.5, 3) * (0.0 if k % 53 == 0 else 1.0)  # zero rate: exp's small-angle branch
        b_a = rng.normal(0.0, 0.1, 3) if k % 3 else None
        b_g = rng.normal(0.0, 0.01, 3) if k % 2 else None
        if k % 71 == 0:
            f = np.array([np.nan, 0.0, 9.81])  # ignored
        if k % 89 == 0 and b_a is not None:
            b_a = np.array([np.inf, 0.0, 0.0])  # bias ignored, sample used
        yield t, f, w, q, b_a, b_g


@pytest.mark.parametrize("ground_slope", [0.03, None])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_predict_matches_the_plain_numpy_formulation_bit_for_bit(seed, ground_slope):
    s = WorldVelocitySettings(tilt_bias_std=0.17, ground_plane=True, ground_plane_bias_std=ground_slope)
    f, ref = WorldVelocityFilter(s), _PlainPredict(s)
    for t, acc, gyr, q, b_a, b_g in _imu_stream(seed):
        f.predict(t, acc, gyr, q, b_a, b_g)
        ref.predict(t, acc, gyr, q, b_a, b_g)
        assert np.array_equal(f.x, ref.x) and np.array_equal(f.P, ref.P)
        assert f.t == ref.t
    assert np.array_equal(np.asarray(f._V), ref.V) and np.array_equal(np.asarray(f._q_g), ref.q_g)
    assert len(f._hist) == len(ref.hist)
    for a, b in zip(f._hist, ref.hist):
        assert a[0] == b[0] and all(np.array_equal(np.asarray(u), np.asarray(v)) for u, v in zip(a[1:], b[1:]))
    # The history is queried with fresh arrays (it holds the state arrays themselves, which are never mutated).
    t_mid = f._hist[-1][0] - 0.0123
    V, q_g = f._at(t_mid)
    V[:] = 1e9
    q_g[:] = 1e9
    assert np.all(np.abs(np.asarray(f._hist[-1][1])) < 1e6)


def test_predict_propagates_the_covariance_as_F_P_Ft_plus_Q():
    s = WorldVelocitySettings(tilt_bias_std=0.17, ground_plane=True, ground_plane_bias_std=0.03)  # + the slope
    f = WorldVelocityFilter(s)
    n = len(f.x)
    assert n == 10
    rng = np.random.default_rng(7)
    q = rng.normal(size=4)
    f.predict(0.0, [0.1, 0.2, 9.8], [0.0, 0.0, 0.0], q)
    A = rng.normal(size=(n, n))
    f.P = A @ A.T + np.eye(n)  # a full covariance
    P0 = f.P.copy()
    dt = 0.005
    f.predict(dt, [0.1, 0.2, 9.8], [0.0, 0.0, 0.0], q)
    R = rotation_matrix(q / np.linalg.norm(q))
    phi = math.exp(-dt / s.tilt_bias_tau_s)
    phi_g = math.exp(-dt / s.ground_plane_bias_tau_s)
    F = np.eye(n)
    F[:3, 3:6] = -R * dt
    F[0, 6] = F[1, 7] = -dt  # the slope b_g does not act on v: only on what the ground plane shows
    F[6, 6] = F[7, 7] = phi
    F[8, 8] = F[9, 9] = phi_g
    Q = np.diag([s.accel_noise ** 2 * dt] * 3 + [s.bias_walk ** 2 * dt] * 3 + [s.tilt_bias_std ** 2 * (1 - phi ** 2)] * 2
                + [s.ground_plane_bias_std ** 2 * (1 - phi_g ** 2)] * 2)
    assert np.allclose(f.P, F @ P0 @ F.T + Q, rtol=1e-12, atol=1e-15)


# -- simulated IMU ------------------------------------------------------------------------------------------------


def test_simulated_imu_matches_the_plain_formulation_bit_for_bit():
    from nova.sim.config import ImuNoiseConfig
    from nova.sim.imu import SimulatedImu
    from nova.sim.vehicle import PlantState

    cfg, hz = ImuNoiseConfig(), 200.0
    imu = SimulatedImu(cfg, hz, np.random.default_rng(11))
    rng_ref = np.random.default_rng(11)
    ab, gb = rng_ref.normal(0.0, cfg.accel_bias_init_mps2, 3), rng_ref.normal(0.0, cfg.gyro_bias_init_rps, 3)
    dt, last_v = 1.0 / hz, None
    rng = np.random.default_rng(12)
    for k in range(400):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        st = PlantState(p_W=rng.normal(size=3), v_W=rng.normal(size=3) * 5, q_WB=q, w_B=rng.normal(size=3),
                        u=np.zeros(4), a_W=rng.normal(size=3), on_ground=k % 50 == 0)
        got = imu.sample(k * dt, st)
        a_W = st.a_W if last_v is None or st.on_ground else (st.v_W - last_v) / dt
        last_v = st.v_W.copy()
        n = rng_ref.standard_normal(12)
        ab = ab + cfg.accel_bias_walk * math.sqrt(dt) * n[6:9]
        gb = gb + cfg.gyro_bias_walk * math.sqrt(dt) * n[9:12]
        accel = rotation_matrix(q).T @ (a_W - np.array([0.0, 0.0, -9.81])) + ab + cfg.accel_noise_mps2 * n[0:3]
        gyro = st.w_B + gb + cfg.gyro_noise_rps * n[3:6]
        assert np.array_equal(got.accel_B, accel) and np.array_equal(got.gyro_B, gyro) and got.t == k * dt


# -- ground-truth identity of a detection --------------------------------------------------------------------------


def _identity_reference(seg: np.ndarray, box) -> int:
    """The best-IoU label among those with a pixel in the box, from every label's full-image bounds."""
    h, w = seg.shape
    cx, cy, bw, bh = box
    bx0, bx1, by0, by1 = cx - bw / 2, cx + bw / 2, cy - bh / 2, cy + bh / 2
    x0, x1 = int(max(0, bx0)), int(min(w, bx1 + 1))
    y0, y1 = int(max(0, by0)), int(min(h, by1 + 1))
    labels = [int(v) for v in np.unique(seg[y0:y1, x0:x1]) if v > 0]
    best, best_iou = 0, -1.0
    for lab in labels:
        ys, xs = np.nonzero(seg == lab)
        lx0, lx1, ly0, ly1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
        inter = max(0.0, min(bx1, lx1) - max(bx0, lx0)) * max(0.0, min(by1, ly1) - max(by0, ly0))
        union = bw * bh + (lx1 - lx0) * (ly1 - ly0) - inter
        iou = inter / union if union > 0 else 0.0
        if iou > best_iou:
            best, best_iou = lab, iou
    return best


def test_frame_identity_matches_the_full_image_reference():
    pytest.importorskip("nova._core.sim")
    from nova.sensors import CameraFrame, SimTruth
    from nova.sim.runner import frame_identity

    rng = np.random.default_rng(5)
    n_single = n_multi = 0
    for k in range(300):
        seg = np.zeros((120, 160), np.int32)
        for lab in range(1, int(rng.integers(1, 6)) + 1):
            x, y = int(rng.integers(0, 150)), int(rng.integers(0, 110))
            seg[y:y + int(rng.integers(2, 60)), x:x + int(rng.integers(2, 80))] = lab
        box = (float(rng.uniform(0, 160)), float(rng.uniform(0, 120)), float(rng.uniform(1, 80)),
               float(rng.uniform(1, 60)))
        frame = CameraFrame(t=0.0, rgb=None, depth_m=np.zeros((120, 160), np.float32),
                            sim_truth=SimTruth(np.zeros((120, 160), np.float32), seg))
        got = frame_identity(frame, box)
        if got is None:  # the box lies outside the image
            continue
        assert got == _identity_reference(seg, box)
        present = np.unique(seg[max(0, int(box[1] - box[3] / 2)):int(box[1] + box[3] / 2 + 1),
                                max(0, int(box[0] - box[2] / 2)):int(box[0] + box[2] / 2 + 1)])
        n_single += int((present > 0).sum() == 1)
        n_multi += int((present > 0).sum() > 1)
    assert n_single > 20 and n_multi > 20  # both paths exercised
    # One label with a poor overlap still wins (it is the only candidate).
    seg = np.zeros((50, 50), np.int32)
    seg[0:40, 0:40] = 2
    frame = CameraFrame(t=0.0, rgb=None, depth_m=np.zeros((50, 50), np.float32),
                        sim_truth=SimTruth(np.zeros((50, 50), np.float32), seg))
    assert frame_identity(frame, (39.0, 39.0, 2.0, 2.0)) == 2
    assert frame_identity(frame, (45.0, 45.0, 4.0, 4.0)) == 0
    assert frame_identity(CameraFrame(t=0.0, rgb=None, depth_m=seg.astype(np.float32)), (5, 5, 2, 2)) is None
