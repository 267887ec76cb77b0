"""The attitude source's tilt error (issue 15, step 2): the ground plane in the stereo depth measures the horizontal
acceleration bias it makes (nova.pipeline.ground_plane), and the world-velocity filter's tilt-bias state keeps v_W
from drifting under a constant 0.7° roll/pitch error where the depth odometry cannot see the motion. Pure numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nova.config import NovaConfig
from nova.estimation.world_velocity import WorldVelocityFilter, WorldVelocitySettings
from nova.pipeline.camera import CameraGeometry
from nova.pipeline.ground_plane import GroundPlaneTilt
from nova.rotations import quat_mul, rotation_matrix

G = 9.81
DT = 0.005
CONFIG = NovaConfig()
CAMERA = CameraGeometry(CONFIG)
# the step-2 settings (off by default until an untouched-seed campaign: docs/simulation.md, "Step 2")
SETTINGS = WorldVelocitySettings(tilt_bias_std=0.17, ground_plane=True, odometry_stamp_std_s=0.0012)


def _rotvec(r) -> np.ndarray:
    r = np.asarray(r, dtype=float)
    a = float(np.linalg.norm(r))
    if a < 1e-15:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(a / 2)], math.sin(a / 2) * r / a])


def _pose(yaw: float, pitch: float = math.radians(25.0)) -> np.ndarray:
    """q_WB: heading yaw, nose down by pitch (the camera looks at the ground ahead)."""
    return quat_mul(_rotvec([0.0, 0.0, yaw]), _rotvec([0.0, pitch, 0.0]))


def _ground_depth(q_WB: np.ndarray, height_m: float, slope=(0.0, 0.0), noise=0.0, rng=None) -> np.ndarray:
    """The camera's z-depth image (m, 0 = no return) of the plane z = slope · (x, y) − height_m below the drone,
    within 20 m; per-pixel noise std noise · z² (a stereo camera's error grows as z²)."""
    w, h = CAMERA.image_size
    v, u = np.mgrid[0:h, 0:w]
    rays_C = np.stack([(u - CAMERA.cx) / CAMERA.fx, (v - CAMERA.cy) / CAMERA.fy, np.ones(u.shape)], -1)
    R = rotation_matrix(q_WB)
    d_W = rays_C @ (R @ CAMERA.R_BC).T  # per unit z-depth
    o_W = R @ CAMERA.t_BC
    n = np.array([-slope[0], -slope[1], 1.0])
    s = (-height_m - o_W @ n) / (d_W @ n)  # o + s d on the plane n · p = −height
    depth = np.where((s > 0.3) & (s < 20.0), s, 0.0)
    if noise > 0:
        depth = np.where(depth > 0, depth + rng.normal(0.0, 1.0, depth.shape) * noise * depth ** 2, 0.0)
    return depth.astype(np.float32)


@pytest.mark.parametrize("tilt_deg", [(0.7, 0.0), (0.0, -0.7), (0.5, 0.5), (0.0, 0.0)])
@pytest.mark.parametrize("yaw", [0.0, 2.0])
def test_the_ground_plane_measures_the_tilt_bias(tilt_deg, yaw):
    """q_TB = R_tilt(δ) ⊗ q_WB: the ground fitted in T is tilted by δ, b_t = g (δ_y, −δ_x), whatever the heading."""
    d = np.radians(tilt_deg)
    q_true = _pose(yaw)
    q_TB = quat_mul(_rotvec([d[0], d[1], 0.0]), q_true)
    depth = _ground_depth(q_true, 3.0, noise=0.002, rng=np.random.default_rng(3))
    m = GroundPlaneTilt(CAMERA, SETTINGS).measure(depth, q_TB, -3.2)  # the guess 0.2 m off
    assert m is not None
    expected = G * np.array([d[1], -d[0]])
    assert np.all(np.abs(m.bias_T_mps2 - expected) < 0.01), (m.bias_T_mps2, expected)  # 0.06° of tilt
    sd = np.sqrt(np.diag(m.covariance_T))
    assert np.all(sd >= SETTINGS.ground_plane_floor_mps2) and np.all(sd < 0.05)
    assert m.n_points >= SETTINGS.ground_plane_min_points


def test_no_measurement_on_a_ramp_a_strip_or_far_from_the_guess():
    q = _pose(0.0)
    gp = GroundPlaneTilt(CAMERA, SETTINGS)
    assert gp.measure(_ground_depth(q, 3.0, slope=(math.tan(math.radians(6.0)), 0.0)), q, -3.0) is None  # a ramp
    assert gp.measure(_ground_depth(q, 3.0), q, -6.0) is None  # nothing within 0.5 m of the guess
    strip = _ground_depth(q, 3.0)
    strip[:, : strip.shape[1] // 2 - 8] = 0.0
    strip[:, strip.shape[1] // 2 + 8:] = 0.0
    assert gp.measure(strip, q, -3.0) is None  # 16 px wide: the slope across it is unobserved
    assert gp.measure(np.zeros_like(strip), q, -3.0) is None
    assert gp.measure(_ground_depth(q, 3.0), q, float("nan")) is None
    with pytest.raises(ValueError, match="2-D image"):
        gp.measure(np.zeros((4, 4, 3)), q, -3.0)


def test_the_target_box_is_left_out():
    q = _pose(0.0)
    depth = _ground_depth(q, 3.0)
    h, w = depth.shape
    box = (w / 2, h * 0.75, 200.0, 100.0)
    depth[int(h * 0.75 - 50):int(h * 0.75 + 50), int(w / 2 - 100):int(w / 2 + 100)] = 2.0  # an object, not ground
    gp = GroundPlaneTilt(CAMERA, WorldVelocitySettings(ground_plane_gate_m=5.0))  # its points would be inliers
    m = gp.measure(depth, q, -3.0, exclude=box)
    assert m is not None and np.all(np.abs(m.bias_T_mps2) < 1e-3)


def _hover_with_tilt_error(settings: WorldVelocitySettings, ground_plane: bool, t_end: float = 30.0):
    """Hovering (v_W = 0) and turning at 0.2 rad/s; the attitude source's roll/pitch is off by a constant 0.7°
    about both axes. Odometry pairs see only y and z (a corridor along x, the pipeline's 0.7 s pairs); with
    ground_plane, a synthetic ground image each 0.1 s. Returns the largest |v_x| error after 5 s."""
    f = WorldVelocityFilter(settings)
    gp = GroundPlaneTilt(CAMERA, settings)
    delta = np.radians([0.7, 0.7, 0.0])
    q_err = _rotvec(delta)
    corridor = np.diag([0.0, 1e7, 1e7])
    worst, t_pair = 0.0, 0.0
    for k in range(int(t_end / DT) + 1):
        t = k * DT
        q_true = _rotvec([0.0, 0.0, 0.2 * t])
        q_fc = quat_mul(q_err, q_true)
        f_B = rotation_matrix(q_true).T @ np.array([0.0, 0.0, G])
        f.predict(t, f_B, np.array([0.0, 0.0, 0.2]), q_fc)
        if k % 140 == 0 and k > 0:
            assert f.update_odometry(t_pair, t, np.zeros(3), corridor) in ("applied", "gated")
            t_pair = t
        if ground_plane and k % 20 == 0:
            q_seen = _pose(0.2 * t)  # the camera pitched at the ground, same tilt error
            m = gp.measure(_ground_depth(q_seen, 3.0), quat_mul(q_err, q_seen), -3.0)
            assert m is not None
            assert f.update_tilt_bias(m.bias_T_mps2, m.covariance_T) == "applied"
        if t > 5.0:
            worst = max(worst, abs(float(f.v[0])))
    return worst, f


def test_a_constant_tilt_error_no_longer_drifts_v_W():
    """Without the tilt state the 0.12 m/s² of gravity the 0.7° tilt leaves in the horizontal integrates along the
    unobserved corridor axis (the body-frame bias cannot hold it: it turns with the heading). With the ground plane
    it stays small: not zero, because the filter cannot tell a tilt error from a slope of the ground it sees
    (``ground_plane_bias_std``, 0.03 m/s²), and its std along the corridor says so."""
    old, _ = _hover_with_tilt_error(WorldVelocitySettings(tilt_bias_std=None, ground_plane=False), ground_plane=False)
    new, f = _hover_with_tilt_error(SETTINGS.model_copy(update={"ground_plane_bias_std": 0.03}), ground_plane=True)
    assert old > 1.0, old
    assert new < 0.25, new
    assert new < 0.5 * f.std[0], (new, f.std)
    exact, _ = _hover_with_tilt_error(SETTINGS, ground_plane=True)  # the default: no slope state
    assert exact < 0.01, exact  # a ground known to be level
    b_expected = G * np.radians([0.7, -0.7])
    assert np.all(np.abs(f.tilt_bias - b_expected) < 0.02), f.tilt_bias


def test_tilt_bias_update_gates_and_rejects_bad_input():
    f = WorldVelocityFilter(SETTINGS)
    assert f.update_tilt_bias([0.1, 0.0], np.eye(2) * 1e-4) == "applied"
    assert abs(f.tilt_bias[0] - 0.1) < 0.01
    assert f.update_tilt_bias([5.0, 0.0], np.eye(2) * 1e-4) == "gated"
    assert f.update_tilt_bias([np.nan, 0.0], np.eye(2)) == "skipped"
    old = WorldVelocityFilter(WorldVelocitySettings(tilt_bias_std=None, ground_plane=False))  # no tilt-bias state
    assert len(old.x) == 6 and old.update_tilt_bias([0.1, 0.0], np.eye(2)) == "skipped"
    assert np.all(old.tilt_bias == 0.0)
    with pytest.raises(ValueError, match="tilt_bias_std"):
        WorldVelocitySettings(tilt_bias_std=None, ground_plane=True)
