"""The simulator's native kernels against their Python/numpy references: the vehicle (plant + rate loop), the
simulated mono disparity and the per-label boxes. Each must give the reference's bits, not just close values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nova.config import NovaConfig
from nova.sensors import CameraFrame, SimTruth
from nova.sim.config import InnerLoopConfig, PlantConfig
from nova.sim.vehicle import InnerLoop, Plant, flight_vehicle

_native = pytest.importorskip("nova._core.sim")

VEH = NovaConfig().control.vehicle


def _snapshot(plant: Plant, inner: InnerLoop):
    return (list(plant._p), list(plant._v), tuple(plant._q), list(plant._w), list(plant._u), list(plant._a),
            list(plant._gust), list(inner._integral), plant._on_ground, plant._noise_i)


def _fly(native: bool, plant_cfg: PlantConfig, p0, seed: int = 3, ticks: int = 2500, lift: float = 1.0):
    """From 1 m up: fly, manoeuvre with saturating rate commands, cut the motors (fall, touch down), re-arm: in chunks of
    1..23 ticks with the command held, natively or through Plant.step + InnerLoop.motor_commands. The thrust is
    `lift` × 0.9–1.3 × the model's weight (a plant weaker than the model needs lift > 1 to stay up)."""
    rng = np.random.default_rng(seed)
    plant, inner = flight_vehicle(VEH, plant_cfg, InnerLoopConfig(), p0, 0.3, np.random.default_rng(seed + 100),
                                  ground_z=0.0)
    plant.native = native
    dt, i, states = 1e-3, 0, []
    while i < ticks:
        n = int(rng.integers(1, 24))
        phase = i / ticks
        armed = not (0.5 < phase < 0.8)
        thrust = float(lift * rng.uniform(0.9, 1.3) * VEH.mass_kg * 9.81)
        rates = rng.normal(0.0, 5.0 if 0.3 < phase < 0.35 else 0.3, 3)  # beyond the 3.84 rad/s clamp at times
        plant.advance(n, dt, inner, thrust, rates, armed=armed)
        states.append(_snapshot(plant, inner))
        i += n
    return states


@pytest.mark.parametrize("plant_cfg, lift", [
    (PlantConfig(), 1.0), (PlantConfig(gust_std_mps=0.0, motor_tau_s=0.0), 1.0),
    (PlantConfig(thrust_scale=0.7, rate_time_constant_scale=2.0, mass_error=0.2), 1.2 / 0.7),
    (PlantConfig.profile("quadx-1kg"), 51.0 / 20.0 / 1.3)], ids=["default", "no-gust-no-lag", "thrust-rates-mass",
                                                                "quadx-1kg-airframe"])
def test_vehicle_kernel_gives_the_python_plant_bits(plant_cfg, lift):
    ref = _fly(False, plant_cfg, [0.0, 0.0, 1.0], lift=lift)
    nat = _fly(True, plant_cfg, [0.0, 0.0, 1.0], lift=lift)
    assert len(ref) == len(nat)
    for k, (a, b) in enumerate(zip(ref, nat)):
        assert a == b, f"chunk {k}: native state differs from Plant.step"
    # The flight was airborne, touched down while disarmed, and the rates moved.
    assert not ref[0][8] and any(s[8] for s in ref[len(ref) // 2:])
    assert max(max(abs(w) for w in s[3]) for s in ref) > 1.0


def test_vehicle_kernel_rejects_bad_input():
    plant = Plant(VEH, PlantConfig(), [0.0, 0.0, 0.0], 0.0, np.random.default_rng(0))
    kernel = plant._kernel_for(InnerLoop(VEH, InnerLoopConfig()))
    x = np.zeros(_native.VehicleKernel.state_size)
    x[6] = 1.0
    with pytest.raises(ValueError, match="noise"):
        kernel.advance(x, 3, 1e-3, 10.0, np.zeros(3), True)
    with pytest.raises(ValueError, match="noise must have shape"):
        kernel.advance(x, 3, 1e-3, 10.0, np.zeros(3), True, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="state must be"):
        kernel.advance(np.zeros(5), 1, 1e-3, 10.0, np.zeros(3), True, np.zeros((1, 3)))
    with pytest.raises(TypeError, match="float64"):
        kernel.advance(x.astype(np.float32), 1, 1e-3, 10.0, np.zeros(3), True, np.zeros((1, 3)))
    with pytest.raises(ValueError, match="dt"):
        kernel.advance(x, 1, 0.0, 10.0, np.zeros(3), True, np.zeros((1, 3)))
    with pytest.raises(ValueError, match="body_rates"):
        kernel.advance(x, 1, 1e-3, 10.0, [0.0, np.nan, 0.0], True, np.zeros((1, 3)))
    with pytest.raises(ValueError, match="mass_kg"):
        _native.VehicleKernel(mass_kg=-1.0, inertia=[1, 1, 1], mixer=np.eye(4), mixer_inverse=np.eye(4),
                              rotor_drag=[0, 0, 0], wind_mean=[0, 0, 0], motor_tau_s=0.0, gust_std=0.0,
                              gust_tau_s=1.0, ground_z=0.0, u_min=0.1, u_max=1.0, rate_kp=[1, 1, 1],
                              rate_ki=[1, 1, 1], rate_max=[1, 1, 1], integrator_limit=1.0)


def _frame(z: np.ndarray) -> CameraFrame:
    return CameraFrame(0.0, None, np.zeros_like(z), SimTruth(z, np.zeros(z.shape, np.int32)))


def _depth_images():
    rng = np.random.default_rng(1)
    smooth = rng.uniform(0.2, 40.0, (48, 64)).astype(np.float32)
    blocky = np.repeat(np.repeat(rng.uniform(0.5, 30.0, (6, 8)), 8, 0), 8, 1).astype(np.float32)
    blocky[:8, :] = np.inf  # sky
    blocky[20, 5:9] = 0.0
    blocky[30, 3] = np.nan
    blocky[40, 40:44] = 1e-5  # below the 1e-3 m floor
    blocky[41, 0] = -2.0
    return [smooth, blocky]


@pytest.mark.parametrize("k", [0, 1], ids=["smooth", "blocky"])
def test_native_mono_disparity_gives_the_numpy_bits(k):
    from nova.depth import SimulatedRelativeDisparity

    z = _depth_images()[k]
    nat, ref = SimulatedRelativeDisparity(seed=4), SimulatedRelativeDisparity(seed=4)
    ref._native = False
    for _ in range(4):  # the scale drifts and the noise field changes between frames
        a, b = nat.relative_disparity(_frame(z)), ref.relative_disparity(_frame(z))
        assert a.dtype == b.dtype == np.float32 and a.shape == b.shape
        assert np.array_equal(a.view(np.int32), b.view(np.int32))
    d, starts = _native.disparity_runs(z)
    assert starts[0] == 0 and np.all(np.diff(starts) > 0) and d.size == starts.size
    if k == 1:
        assert d.size < z.size // 4  # the blocks compress


def test_mono_kernels_reject_bad_input():
    z = np.ones((4, 5), np.float32)
    with pytest.raises(TypeError, match="depth_m"):
        _native.disparity_runs(np.array([["a"]]))
    with pytest.raises(ValueError, match="d_out"):
        _native.disparity_runs(z, np.empty(3, np.float32), np.empty(3, np.int32))
    d, s = _native.disparity_runs(z)
    g = np.ones((4, 5), np.float32)
    with pytest.raises(ValueError, match="run_start"):
        _native.compose_relative_disparity(d, np.array([1]), g, g, 1.0, 0.01, 0.0)
    with pytest.raises(ValueError, match="noise"):
        _native.compose_relative_disparity(d, s, g, np.ones((3, 5), np.float32), 1.0, 0.01, 0.0)


def _label_boxes_numpy(seg):
    counts = np.bincount(seg.ravel(), minlength=1)
    boxes = np.zeros((counts.size, 4), np.int64)
    for lab in np.flatnonzero(counts):
        ys, xs = np.nonzero(seg == lab)
        boxes[lab] = (xs.min(), xs.max() + 1, ys.min(), ys.max() + 1)
    return counts, boxes


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(h=st.integers(1, 30), w=st.integers(1, 30), kmax=st.integers(0, 5), seed=st.integers(0, 10_000))
def test_label_boxes_match_numpy(h, w, kmax, seed):
    seg = np.random.default_rng(seed).integers(0, kmax + 1, (h, w)).astype(np.int32)
    seg[seg == kmax // 2] = 0  # some labels absent
    counts, boxes = _native.label_boxes(seg)
    rc, rb = _label_boxes_numpy(seg)
    assert np.array_equal(counts, rc) and np.array_equal(boxes, rb)
    sub = seg[::2, 1:]  # a strided view
    assert np.array_equal(_native.label_boxes(sub)[1], _label_boxes_numpy(np.ascontiguousarray(sub))[1])


def test_label_boxes_reject_bad_input():
    with pytest.raises(ValueError, match="-1 is negative"):
        _native.label_boxes(np.array([[0, -1]], np.int32))
    with pytest.raises(TypeError, match="int32"):
        _native.label_boxes(np.zeros((2, 2), np.float32))
    with pytest.raises(ValueError, match="2-D"):
        _native.label_boxes(np.zeros(4, np.int32))


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_native_render_decode_gives_the_mujoco_renderer_bits(scale):
    from nova.sim.world import make_world
    from nova.sim.world.render import egl_available

    ok, why = egl_available()
    if not ok:
        pytest.skip(why)
    # building-transition: decoys (labels 2, 3), low-texture walls; one render pass instead of two, same images.
    a = make_world("building-transition", 0, render=True, render_rgb=False, render_scale=scale)
    b = make_world("building-transition", 0, render=True, render_rgb=False, render_scale=scale)
    assert a._renderer.native_decode
    b._renderer.native_decode = False
    labels = set()
    for k in range(3):
        t = 2.0 + 4.0 * k
        st = a.target_state(t)
        p = np.asarray(st.p_W, float) - 7.0 * np.array([np.cos(st.yaw), np.sin(st.yaw), 0.0])
        p[2] = 1.5
        q = np.array([np.cos(st.yaw / 2), 0.0, 0.0, np.sin(st.yaw / 2)])
        fa, fb = a.observe(t, p, q), b.observe(t, p, q)
        for x, y in ((fa.depth_m, fb.depth_m), (fa.sim_truth.depth_m, fb.sim_truth.depth_m)):
            assert x.dtype == y.dtype == np.float32 and np.array_equal(x.view(np.uint32), y.view(np.uint32))
        assert fa.sim_truth.seg.dtype == np.int32 and np.array_equal(fa.sim_truth.seg, fb.sim_truth.seg)
        labels |= set(np.unique(fa.sim_truth.seg).tolist())
        assert np.isinf(fa.sim_truth.depth_m).any() and np.isfinite(fa.sim_truth.depth_m).any()
    assert 1 in labels


def test_render_decode_rejects_bad_input():
    rgb = np.zeros((2, 3, 3), np.uint8)
    depth = np.zeros((2, 3), np.float32)
    table = np.full((1, 2), -1, np.int32)
    lab, prim = np.zeros(2, np.int32), np.full(2, -1, np.int64)
    low, thin = np.zeros(0, bool), np.zeros(0, np.float32)
    z, seg, lo, th = _native.decode_render(rgb, depth, table, lab, prim, low, thin, 5, -0.5, 0.1, 396.0)
    assert np.all(np.isinf(z)) and not seg.any() and not lo.any() and not th.any()  # nothing hit
    rgb[0, 0] = (7, 0, 0)
    with pytest.raises(IndexError, match="segmentation id 7"):
        _native.decode_render(rgb, depth, table, lab, prim, low, thin, 5, -0.5, 0.1, 396.0)
    with pytest.raises(TypeError, match="depth_buffer"):
        _native.decode_render(rgb, depth.astype(np.float64), table, lab, prim, low, thin, 5, -0.5, 0.1, 396.0)
    with pytest.raises(ValueError, match="depth_buffer must have shape"):
        _native.decode_render(rgb, depth[:1], table, lab, prim, low, thin, 5, -0.5, 0.1, 396.0)
