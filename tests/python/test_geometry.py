"""Frame conventions of nova._core.geometry (quaternions [w, x, y, z], Hamilton; FLU body; target frame)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from nova._core import geometry as g
from nova.config import NovaConfig


def test_seed_extrinsic_maps_optical_axes_to_flu_body():
    ext = NovaConfig().extrinsics
    E = g.CameraExtrinsics(q_BC=ext.q_BC, t_BC=ext.t_BC)
    np.testing.assert_allclose(g.quat_rotate(E.q_BC, [0, 0, 1]), [1, 0, 0], atol=1e-12)   # optical axis → forward
    np.testing.assert_allclose(g.quat_rotate(E.q_BC, [1, 0, 0]), [0, -1, 0], atol=1e-12)  # camera right → −y
    np.testing.assert_allclose(g.quat_rotate(E.q_BC, [0, 1, 0]), [0, 0, -1], atol=1e-12)  # camera down → −z
    np.testing.assert_allclose(g.camera_to_body(E, [0, 0, 5]), [5.061, 0.047, -0.065], atol=1e-12)


def test_quaternion_storage_is_wxyz_and_hamilton():
    qz90 = g.yaw_quat(math.pi / 2)
    np.testing.assert_allclose(qz90, [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    np.testing.assert_allclose(g.quat_rotate(qz90, [1, 0, 0]), [0, 1, 0], atol=1e-12)
    # i ⊗ j = k in the Hamilton convention.
    np.testing.assert_allclose(g.quat_multiply([0, 1, 0, 0], [0, 0, 1, 0]), [0, 0, 0, 1], atol=1e-12)
    # composition order: (a ⊗ b) ⊙ v = a ⊙ (b ⊙ v)
    a, b = g.quat_exp([0.3, -0.1, 0.7]), g.quat_exp([-0.5, 0.2, 0.1])
    v = np.array([0.4, 2.0, -1.0])
    np.testing.assert_allclose(g.quat_rotate(g.quat_multiply(a, b), v), g.quat_rotate(a, g.quat_rotate(b, v)))


def test_back_projection_matches_the_seed_equation_vectorised():
    K = g.PinholeIntrinsics()
    px = np.array([[400.0, 100.0], [0.0, 479.0], [K.cx, K.cy]])
    z = np.array([8.0, 2.5, 3.0])
    p = g.back_project(K, px, z)
    expected = np.stack([(px[:, 0] - K.cx) * z / K.fx, (px[:, 1] - K.cy) * z / K.fy, z], axis=1)
    np.testing.assert_allclose(p, expected)
    np.testing.assert_allclose(g.project(K, p), px, atol=1e-9)
    np.testing.assert_allclose(g.back_project(K, px, 2.0)[:, 2], 2.0)  # scalar depth broadcasts


def test_robot_in_target_frame():
    # Level drone, target 10 m ahead and 2 m below: the robot is 10 m behind and 2 m above the target.
    np.testing.assert_allclose(g.robot_in_target([1, 0, 0, 0], [10, 0, -2]), [-10, 0, 2])
    # Yawed +90°, the same body-frame sighting puts the robot on T's −y side.
    np.testing.assert_allclose(g.robot_in_target(g.yaw_quat(math.pi / 2), [10, 0, 0]), [0, -10, 0], atol=1e-12)


def test_yaw_only_and_double_cover():
    q = g.quat_exp([0.2, -0.3, 1.1])
    y = g.yaw_only(q)
    assert g.yaw(y) == pytest.approx(g.yaw(q))
    assert abs(g.pitch(y)) < 1e-12 and abs(g.roll(y)) < 1e-12
    np.testing.assert_allclose(g.quat_log(q), g.quat_log(-q), atol=1e-12)


@pytest.mark.parametrize(
    "call, exc",
    [
        (lambda: g.quat_rotate("abc", [0, 0, 1]), TypeError),
        (lambda: g.quat_rotate([0, 0, 0, 0], [0, 0, 1]), ValueError),
        (lambda: g.quat_rotate([1, 0, 0], [0, 0, 1]), ValueError),
        (lambda: g.quat_rotate([1, 0, 0, 0], [[0, 0, 1, 2]]), ValueError),
        (lambda: g.quat_rotate([1, 0, 0, 0], None), TypeError),
        (lambda: g.back_project(g.PinholeIntrinsics(), [[1, 2]], [np.nan]), ValueError),
        (lambda: g.back_project(g.PinholeIntrinsics(), [[1, 2], [3, 4]], [1, 2, 3]), ValueError),
        (lambda: g.project(g.PinholeIntrinsics(), [0, 0, -1]), ValueError),
        (lambda: g.PinholeIntrinsics(fx=-1.0), ValueError),
        (lambda: g.yaw_quat(float("inf")), ValueError),
        (lambda: g.robot_in_target([1, 0, 0, 0], [[1 + 2j, 0, 0]]), TypeError),
    ],
)
def test_bad_input_raises_clear_errors(call, exc):
    with pytest.raises(exc):
        call()


finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(q=hnp.arrays(np.float64, 4, elements=st.floats(-10, 10)), v=hnp.arrays(np.float64, (5, 3), elements=finite))
def test_fuzz_rotation_preserves_norm_or_rejects(q, v):
    if np.linalg.norm(q) < 1e-12:
        with pytest.raises(ValueError):
            g.quat_rotate(q, v)
        return
    out = g.quat_rotate(q, v)
    assert out.shape == (5, 3)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), np.linalg.norm(v, axis=1), rtol=1e-9, atol=1e-6)


@settings(max_examples=200, deadline=None)
@given(
    arr=hnp.arrays(
        st.sampled_from([np.float64, np.float32, np.int32, np.uint8]),
        hnp.array_shapes(min_dims=0, max_dims=3, max_side=4),
    )
)
def test_fuzz_any_array_gives_result_or_clean_error(arr):
    K = g.PinholeIntrinsics()
    for fn in (lambda: g.back_project(K, arr, 1.0), lambda: g.camera_to_body(g.CameraExtrinsics(), arr),
               lambda: g.quat_exp(arr)):
        try:
            out = fn()
        except (ValueError, TypeError):
            continue
        if np.all(np.abs(arr.astype(np.float64)) < 1e150):
            assert np.all(np.isfinite(out))
