"""The fast mode's stereo noise is drawn per pixel (not once per ray block), and what that changes for the onboard
depth odometry: with one draw per 8 × 8 block, the block averages keep the full per-pixel σ, the trunks' normals
are noise and the along-track motion sticks to the guess (docs/simulation-world.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nova._core import sim as native
from nova.config import NovaConfig
from nova.pipeline import NativeOdometry
from nova.rotations import quat_mul
from nova.sim.world import make_world
from nova.sim.world.stereo import StereoModel

FX, B, ZMIN, ZMAX = 325.2, 0.095, 0.3, 20.0


def _model(native_path: bool, seed: int = 3) -> StereoModel:
    m = StereoModel(FX, B, ZMIN, ZMAX, 48, 64, seed=seed)
    m._native = native_path
    return m


def _inputs(seed: int):
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.1, 25.0, (48, 64)).astype(np.float32)
    z[rng.random(z.shape) < 0.05] = np.inf
    meas = np.where(rng.random(z.shape) < 0.2, 0.0, z).astype(np.float32)  # holes of the coarse model
    meas[~np.isfinite(meas)] = 0.0
    return z, meas


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_native_pixel_noise_gives_the_numpy_bits(seed):
    z, meas = _inputs(seed)
    a, b = meas.copy(), meas.copy()
    _model(True).pixel_noise(a, z)
    _model(False).pixel_noise(b, z)
    assert np.array_equal(a.view(np.uint32), b.view(np.uint32))
    assert np.all(a[meas == 0] == 0)  # holes stay holes
    ok = a > 0
    assert np.all((a[ok] >= ZMIN) & (a[ok] <= ZMAX))
    assert not np.array_equal(a[ok], z[ok])  # noise was added


def test_pixel_noise_has_the_stereo_sigma_and_is_independent_per_pixel():
    m = StereoModel(FX, B, ZMIN, ZMAX, 480, 640, seed=1)
    z = np.full((480, 640), 6.0, np.float32)
    out = m.pixel_noise(z.copy(), z)
    err = (out - z).astype(np.float64)
    sigma = 6.0 ** 2 * 0.08 / (FX * B)
    assert err.std() == pytest.approx(sigma, rel=0.05)
    # 8 × 8 block means: σ / 8 for independent pixels (σ for one draw per block, as before the change).
    blocks = err.reshape(60, 8, 80, 8).mean(axis=(1, 3))
    assert blocks.std() == pytest.approx(sigma / 8, rel=0.15)


def test_pixel_noise_rejects_bad_input():
    z = np.ones((4, 5), np.float32)
    n = np.zeros((4, 5), np.float32)
    with pytest.raises(TypeError, match="float32"):
        native.pixel_noise_into(np.ones((4, 5)), z, n, FX, B, ZMIN, ZMAX, 0.08)
    with pytest.raises(ValueError, match="contiguous"):
        native.pixel_noise_into(np.ones((4, 10), np.float32)[:, ::2], z, n, FX, B, ZMIN, ZMAX, 0.08)
    with pytest.raises(ValueError, match="shape"):
        native.pixel_noise_into(z.copy(), np.ones((3, 5), np.float32), n, FX, B, ZMIN, ZMAX, 0.08)
    with pytest.raises(ValueError, match="normal"):
        native.pixel_noise_into(z.copy(), z, np.zeros((4, 4), np.float32), FX, B, ZMIN, ZMAX, 0.08)
    with pytest.raises(ValueError, match="fx"):
        native.pixel_noise_into(z.copy(), z, n, 0.0, B, ZMIN, ZMAX, 0.08)
    with pytest.raises(ValueError, match="z_min"):
        native.pixel_noise_into(z.copy(), z, n, FX, B, 2.0, 1.0, 0.08)
    with pytest.raises(ValueError, match="sigma"):
        native.pixel_noise_into(z.copy(), z, n, FX, B, ZMIN, ZMAX, float("nan"))


def _q(yaw: float, pitch: float) -> np.ndarray:
    """q_WB for a yaw, then a nose-down pitch (FLU body)."""
    return quat_mul(np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]),
                    np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]))


@pytest.mark.parametrize("pixel_noise, recovered", [(True, True), (False, False)])
def test_fast_mode_odometry_sees_the_forest_motion_only_with_per_pixel_noise(pixel_noise, recovered):
    """Pitched 25° forward over the forest trail, 1.25 m forward between two fast-mode frames, the odometry
    started from half the motion: per-pixel noise recovers it, one draw per ray block leaves it near the guess.
    A result left near its guess claims no information along the motion: the guess-independence probe removes it
    (status degenerate). The world is deterministic for its seed, so are these numbers."""
    cfg = NovaConfig()
    world = make_world("forest-trail", seed=2, render=False, camera=cfg.camera, extrinsics=cfg.extrinsics)
    world.pixel_noise = pixel_noise
    ts = world.target_state(30.0)
    heading = math.atan2(ts.v_W[1], ts.v_W[0])
    u = np.array([math.cos(heading), math.sin(heading), 0.0])
    p0 = np.asarray(ts.p_W, dtype=float) - 9.0 * u + np.array([0.0, 0.0, 3.0])
    q = _q(heading, math.radians(25.0))
    along, removed = [], []
    for k in range(6):  # six pairs along the trail (fresh noise each frame)
        a = p0 + 2.0 * k * u
        d = 1.25 * u
        f0, f1 = world.observe(30.0, a, q), world.observe(30.0, a + d, q)
        odo = NativeOdometry(cfg)
        r = odo._odo.estimate(f0.depth_m, q, f1.depth_m, q, 0.5 * d)
        assert r.usable
        along.append(float(np.asarray(r.delta_p_T) @ d / (d @ d)))
        removed.append(r.probe_removed)
    along, removed = np.array(along), np.array(removed)
    if recovered:  # measured 0.49 0.99 1.00 0.98 0.89 0.41: two spots see too few trunks either way
        assert np.sum(along > 0.85) >= 4, along
    else:  # measured 0.41 0.56 0.68 0.56 0.53 0.43
        assert np.all(along < 0.75), along
    # Near the guess (half the motion): never reported as observed (measured: 2 directions removed on each). The
    # probe also removes 1-2 directions of three recovered pairs (guess_retained 0.27, 0.66 / 0.59, 0.53 of 0.15 m:
    # their two starts ended 4-10 cm apart; docs/estimation.md).
    assert np.all(removed[along < 0.6] == 2), (along, removed)
