import numpy as np

from wscli.rotations import (
    euler_xyx_from_matrix,
    matrix_from_euler_xyx,
    rotation_angle,
    rotation_vector,
    skew,
    vee,
)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(b):
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_matrix_is_rx_ry_rx():
    rng = np.random.default_rng(10)
    for a, b, lam in rng.uniform(-np.pi, np.pi, size=(20, 3)):
        expected = _rx(a) @ _ry(b) @ _rx(lam)
        np.testing.assert_allclose(matrix_from_euler_xyx([a, b, lam]), expected, atol=1e-14)


def test_angles_round_trip_through_the_matrix():
    rng = np.random.default_rng(11)
    angles = rng.uniform(-np.pi, np.pi, size=(500, 3))
    R = matrix_from_euler_xyx(angles)
    back = euler_xyx_from_matrix(R)
    np.testing.assert_allclose(matrix_from_euler_xyx(back), R, atol=1e-12)
    # Small tilts come back as small angles, not as their (alpha + pi, -beta, lambda + pi) twin.
    small = rng.uniform(-0.3, 0.3, size=(100, 3))
    np.testing.assert_allclose(euler_xyx_from_matrix(matrix_from_euler_xyx(small)), small,
                               atol=1e-10)


def test_gimbal_lock_at_home():
    R = matrix_from_euler_xyx([0.4, 0.0, 0.3])
    a, b, lam = euler_xyx_from_matrix(R)
    assert b == 0.0 and lam == 0.0
    np.testing.assert_allclose(a, 0.7, atol=1e-12)


def test_skew_vee():
    rng = np.random.default_rng(12)
    v, h = rng.normal(size=(2, 10, 3))
    np.testing.assert_allclose(skew(v) @ h[..., None], np.cross(v, h)[..., None], atol=1e-14)
    np.testing.assert_allclose(vee(skew(v)), v)


def test_rotation_vector_inverts_the_exponential():
    """R = exp(skew(v)) by Rodrigues' formula; the rotation vector of R is v (|v| < pi)."""
    rng = np.random.default_rng(13)
    v = rng.normal(size=(20, 3))
    v *= (rng.uniform(0.01, 3.0, 20) / np.linalg.norm(v, axis=1))[:, None]
    a = np.linalg.norm(v, axis=1)[:, None, None]
    K = skew(v / a[..., 0])
    R = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    np.testing.assert_allclose(rotation_vector(R), v, atol=1e-12)


def test_rotation_angle_is_the_rotation_vector_length_at_every_angle():
    """Rodrigues' rotations of known angles, from 1e-9 rad to within 1e-9 of pi: the angle
    comes back to rounding (the trace's arccos alone would lose 8 digits at 1e-9 rad), and
    equals the rotation vector's norm."""
    rng = np.random.default_rng(14)
    angles = np.concatenate([np.geomspace(1e-9, 1.0, 40), rng.uniform(0.0, np.pi, 40),
                             np.pi - np.geomspace(1e-9, 1e-2, 20), [0.0, np.pi]])
    axis = rng.normal(size=(len(angles), 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    a = angles[:, None, None]
    K = skew(axis)
    R = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    got = rotation_angle(R)
    np.testing.assert_allclose(got, angles, rtol=1e-12, atol=1e-15)
    inside = angles < np.pi - 1e-6  # the rotation vector's own precision falls off at pi
    np.testing.assert_allclose(got[inside], np.linalg.norm(rotation_vector(R[inside]), axis=1),
                               rtol=1e-12, atol=1e-15)
