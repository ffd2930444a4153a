import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from rig2wave.motion import rotations as rot


def _slow_euler(angles, order):
    """Reference: explicit elementary matrices multiplied one sample at a time."""
    out = []
    for a in angles:
        R = np.eye(3)
        for ax, v in zip(order, a):
            c, s = np.cos(v), np.sin(v)
            E = {"X": [[1, 0, 0], [0, c, -s], [0, s, c]], "Y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
                 "Z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[ax]
            R = R @ np.array(E)
        out.append(R)
    return np.array(out)


@pytest.mark.parametrize("order", rot.EULER_ORDERS)
def test_euler_matches_slow_reference_and_scipy(order, rng):
    a = rng.uniform(-np.pi, np.pi, (200, 3))
    R = rot.euler_to_matrix(a, order)
    np.testing.assert_allclose(R, _slow_euler(a, order), atol=1e-12)
    np.testing.assert_allclose(R, Rotation.from_euler(order, a).as_matrix(), atol=1e-12)  # intrinsic


@pytest.mark.parametrize("order", rot.EULER_ORDERS)
def test_matrix_to_euler_roundtrip_including_gimbal_lock(order, rng):
    a = rng.uniform(-np.pi, np.pi, (300, 3))
    a[:100, 1] = np.pi / 2 * np.sign(rng.normal(size=100))  # gimbal lock
    R = rot.euler_to_matrix(a, order)
    b = rot.matrix_to_euler(R, order)
    assert np.all(np.abs(b[:, 1]) <= np.pi / 2 + 1e-12)
    np.testing.assert_allclose(rot.euler_to_matrix(b, order), R, atol=1e-9)


def test_partial_orders_compose_in_listed_order():
    R = rot.euler_to_matrix(np.array([0.3, -0.7]), "ZX")
    np.testing.assert_allclose(R, rot.axis_rotation("Z", 0.3) @ rot.axis_rotation("X", -0.7), atol=1e-15)


def test_quaternion_roundtrip_and_convention():
    R = Rotation.random(500, random_state=3).as_matrix()
    q = rot.matrix_to_quat(R)
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(rot.quat_to_matrix(q), R, atol=1e-12)
    ref = Rotation.from_matrix(R).as_quat()  # scipy: x, y, z, w
    ref = np.where(ref[:, 3:] < 0, -ref, ref)
    np.testing.assert_allclose(q, np.concatenate([ref[:, 3:], ref[:, :3]], axis=1), atol=1e-12)


def test_slerp_matches_scipy_and_takes_short_arc(rng):
    R = Rotation.random(2, random_state=5)
    q = rot.matrix_to_quat(R.as_matrix())
    t = np.linspace(0, 1, 11)
    ours = rot.quat_to_matrix(rot.slerp(q[0][None].repeat(11, 0), -q[1][None].repeat(11, 0), t))
    ref = Slerp([0, 1], R)(t).as_matrix()
    np.testing.assert_allclose(ours, ref, atol=1e-12)


def test_quat_continuous_removes_sign_flips():
    q = rot.matrix_to_quat(rot.axis_rotation("Y", np.linspace(0, 2 * np.pi, 50)))
    c = rot.quat_continuous(q)
    assert np.all(np.sum(c[1:] * c[:-1], axis=-1) > 0)
    np.testing.assert_allclose(rot.quat_to_matrix(c), rot.quat_to_matrix(q), atol=1e-12)


def test_swing_is_smallest_rotation(rng):
    u, v = rng.normal(size=(100, 3)), rng.normal(size=(100, 3))
    S = rot.swing(u, v)
    un, vn = u / np.linalg.norm(u, axis=1)[:, None], v / np.linalg.norm(v, axis=1)[:, None]
    np.testing.assert_allclose(np.einsum("nij,nj->ni", S, un), vn, atol=1e-12)
    np.testing.assert_allclose(rot.rotation_angle(S), np.arccos(np.sum(un * vn, 1)), atol=1e-9)
    np.testing.assert_allclose(rot.swing([1.0, 0, 0], [-2.0, 0, 0]) @ [1, 0, 0], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(rot.swing([0.0, 0, 0], [1.0, 0, 0]), np.eye(3))


def test_frame_from_axes_orthonormal():
    Fr = rot.frame_from_axes(np.array([0.1, 1.0, 0.0]), np.array([1.0, 0.2, 0.3]))
    np.testing.assert_allclose(Fr.T @ Fr, np.eye(3), atol=1e-12)
    assert np.linalg.det(Fr) == pytest.approx(1.0)
