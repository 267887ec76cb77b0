"""The collision-cone barrier (control.nmpc.cbf_form = "cone"): what it binds on, against the seed's HOCBF, and the
NMPC that uses it (issue 24)."""

import math

import numpy as np
import pytest

from nova._core import geometry as g
from nova.config import NovaConfig
from nova.control import QuadrotorParams, cone_cbf, hocbf, nmpc_from_config, nmpc_settings_from_config

P = QuadrotorParams()
U_HOVER = [P.hover_input] * 4


def flying(vx):
    x = np.zeros(13)
    x[3] = vx
    x[6:10] = g.yaw_quat(0.0)
    return x


@pytest.mark.parametrize("speed", [5.0, 10.0, 16.7])
def test_a_point_beside_the_path_binds_the_hocbf_but_not_the_cone(speed):
    # A trunk surface 1.5 m beside a straight path, at every distance ahead from 30 m to abreast: the cone's
    # constraint holds all along (the straight line misses it by more than r = 1 m); the squared-distance HOCBF
    # (λ = 2) fails somewhere once 2 v²/λ² > b² − r² (v > 1.1 m/s here).
    x = flying(speed)
    cone = [cone_cbf(x, U_HOVER, [s, 1.5, 0.0], P, 2.0, 1.0)["c"] for s in np.linspace(30.0, 0.0, 61)]
    seed = [hocbf(x, U_HOVER, [s, 1.5, 0.0], P, 2.0, 1.0)["c"] for s in np.linspace(30.0, 0.0, 61)]
    assert min(cone) >= 0.0
    assert min(seed) < 0.0


def test_a_point_on_the_path_binds_the_cone_and_one_behind_does_not():
    x = flying(15.0)
    assert cone_cbf(x, U_HOVER, [10.0, 0.3, 0.0], P, 2.0, 1.0)["h"] < 0.0
    assert cone_cbf(x, U_HOVER, [10.0, 0.3, 0.0], P, 2.0, 1.0)["c"] < 0.0
    assert cone_cbf(x, U_HOVER, [-5.0, 0.3, 0.0], P, 2.0, 1.0)["h"] > 0.0
    # A static point seen from a drone at rest: h = ε ρ > 0, the constraint holds.
    assert cone_cbf(flying(0.0), U_HOVER, [3.0, 0.0, 0.0], P, 2.0, 1.0)["c"] > 0.0


def test_the_cone_jacobians_match_finite_differences():
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = flying(0.0) + 0.3 * rng.standard_normal(13)
        x[3:6] = rng.uniform(-10, 10, 3)
        x[6:10] /= np.linalg.norm(x[6:10])
        u = rng.uniform(2.0, 7.0, 4)
        s = x[0:3] + rng.uniform(2.0, 8.0) * rng.standard_normal(3) / math.sqrt(3) + np.array([3.0, 0, 0])
        w = rng.uniform(-3, 3, 3)
        t = cone_cbf(x, u, s, P, 3.0, 1.0, w)
        h = 1e-6
        for j in range(13):
            e = np.zeros(13)
            e[j] = h
            fd = (cone_cbf(x + e, u, s, P, 3.0, 1.0, w)["c"] - cone_cbf(x - e, u, s, P, 3.0, 1.0, w)["c"]) / (2 * h)
            assert t["J_c_x"][j] == pytest.approx(fd, rel=1e-5, abs=1e-5)
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            fd = (cone_cbf(x, u + e, s, P, 3.0, 1.0, w)["c"] - cone_cbf(x, u - e, s, P, 3.0, 1.0, w)["c"]) / (2 * h)
            assert t["J_c_u"][j] == pytest.approx(fd, rel=1e-5, abs=1e-5)


def test_the_form_is_configured_and_checked():
    assert nmpc_settings_from_config(NovaConfig()).cbf_form == "hocbf"
    cfg = NovaConfig(control={"nmpc": {"cbf_form": "cone"}})
    assert nmpc_settings_from_config(cfg).cbf_form == "cone"
    with pytest.raises(ValueError, match="cbf_form"):
        NovaConfig(control={"nmpc": {"cbf_form": "cones"}})


def test_the_nmpc_with_the_cone_leaves_a_point_beside_the_path_alone_and_dodges_one_on_it():
    # At 15 m/s along +x (the reference keeps that velocity): a point 1.5 m aside gives the same plan as no point;
    # one 0.3 m aside, 12 m ahead, bends the plan away from it.
    cfg = NovaConfig(control={"nmpc": {"cbf_form": "cone", "cbf_lambda": 3.0}})
    x0 = flying(15.0)
    ref = np.tile(x0, (nmpc_settings_from_config(cfg).horizon + 1, 1))
    ref[:, 0] = 15.0 * 0.2 * np.arange(ref.shape[0])

    def plan(points):
        n = nmpc_from_config(cfg)
        res = None
        for _ in range(5):  # a few RTI steps from the same state
            res = n.solve(x0, ref, None if points is None else np.array(points, dtype=float))
        return res

    free = plan(None)
    beside = plan([[12.0, 1.5, 0.0]])
    ahead = plan([[12.0, 0.3, 0.0]])
    assert free.ok and beside.ok and ahead.ok
    np.testing.assert_allclose(np.asarray(beside.X), np.asarray(free.X), atol=1e-6)
    y_at_point = float(np.interp(12.0, np.asarray(ahead.X)[:, 0], np.asarray(ahead.X)[:, 1]))
    assert y_at_point < 0.3 - 0.5  # away from the point (to the right), by half a metre at least
