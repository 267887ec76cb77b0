"""nova.rotations, the one Python quaternion helper: against the native geometry, stacks against single
quaternions bit for bit, the double cover."""

import math

import numpy as np
import pytest

from nova._core import geometry as g
from nova.rotations import quat_conj, quat_mul, rotation_matrix, rotvec_between, yaw

RNG = np.random.default_rng(19)
QS = [np.array([1.0, 0.0, 0.0, 0.0]), np.array([math.cos(0.2), 0.0, 0.0, math.sin(0.2)])] + [
    q / np.linalg.norm(q) for q in RNG.normal(size=(6, 4))]


@pytest.mark.parametrize("q", QS)
def test_rotation_matrix_rotates_like_the_native_geometry(q):
    R = rotation_matrix(q)
    v = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(R @ v, g.quat_rotate(q, v), atol=1e-12)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


@pytest.mark.parametrize("a, b", list(zip(QS, QS[::-1])))
def test_product_is_the_native_hamilton_product(a, b):
    np.testing.assert_allclose(quat_mul(a, b), g.quat_multiply(a, b), atol=1e-12)
    np.testing.assert_allclose(rotation_matrix(quat_mul(a, b)), rotation_matrix(a) @ rotation_matrix(b), atol=1e-12)
    np.testing.assert_allclose(quat_mul(a, quat_conj(a)), [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_stacks_give_the_bits_of_single_quaternions():
    A, B = np.stack(QS), np.stack(QS[::-1])
    assert np.array_equal(quat_mul(A, B), np.stack([quat_mul(a, b) for a, b in zip(A, B)]))
    assert np.array_equal(quat_mul(A, B[0]), np.stack([quat_mul(a, B[0]) for a in A]))  # broadcast
    assert np.array_equal(rotation_matrix(A), np.stack([rotation_matrix(a) for a in A]))
    assert np.array_equal(quat_conj(A)[3], quat_conj(A[3]))
    assert rotation_matrix(A.reshape(2, 4, 4)).shape == (2, 4, 3, 3)


def test_single_quaternions_take_lists_and_tuples():
    q = QS[3]
    assert np.array_equal(rotation_matrix(tuple(q.tolist())), rotation_matrix(q))
    assert np.array_equal(quat_mul(list(q), q), quat_mul(q, q))


def test_yaw_and_rotation_vector():
    for psi in (-3.0, -0.4, 0.0, 1.2, 3.1):
        q = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        assert yaw(q) == pytest.approx(psi)
        assert yaw(q) == pytest.approx(g.yaw(q))
    q = np.array([math.cos(0.2), 0, 0, math.sin(0.2)])
    np.testing.assert_allclose(rotvec_between(q, -q), 0.0)  # q and −q: the same rotation
    np.testing.assert_allclose(rotvec_between(np.array([1.0, 0, 0, 0]), q), [0, 0, 0.4])
    a, b = QS[4], QS[5]
    r = rotvec_between(a, b)  # b = a ⊗ exp(r): r in a's frame
    e = quat_mul(a, g.quat_exp(r))
    assert np.allclose(e, b, atol=1e-9) or np.allclose(e, -b, atol=1e-9)
    assert np.linalg.norm(r) <= math.pi + 1e-12  # the shortest way round


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="shape"):
        rotation_matrix([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        quat_mul(np.zeros(4), np.zeros((2, 3)))
