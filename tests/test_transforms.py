"""Frame conventions (cspace_gym.transforms docstring) and pose utilities."""
import numpy as np
import pytest

from cspace_gym import Feature, check_viewpoint, comet_pro_ae
from cspace_gym.spaces import ideal_position
from cspace_gym.transforms import (NULL_ORIENTATION, device_orientation, euler_zyx, frame_from_normal,
                                   incidence_angle, invert, make_transform, matrix_to_euler_zyx, pose, quat_xyzw,
                                   rot_x, rot_y, rot_z)


def test_euler_zyx_is_z_then_y_then_x(rng):
    a = rng.uniform(-180, 180, (50, 3))
    R = euler_zyx(a)
    np.testing.assert_allclose(R, rot_z(a[:, 0]) @ rot_y(a[:, 1]) @ rot_x(a[:, 2]), atol=1e-12)
    # intrinsic: the x'' axis after alpha_z about z only is the rotated x
    np.testing.assert_allclose(euler_zyx([90, 0, 0]) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(euler_zyx([0, 90, 0]) @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(euler_zyx([0, 0, 90]) @ [0, 1, 0], [0, 0, 1], atol=1e-12)


def test_euler_roundtrip(rng):
    a = np.column_stack([rng.uniform(-179, 179, 200), rng.uniform(-89, 89, 200), rng.uniform(-179, 179, 200)])
    np.testing.assert_allclose(matrix_to_euler_zyx(euler_zyx(a)), a, atol=1e-9)


def test_transform_inverse(rng):
    T = pose(rng.uniform(-500, 500, 3), rng.uniform(-90, 90, 3))
    np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(make_transform(np.eye(3), [1, 2, 3])[:3, 3], [1, 2, 3])


def test_null_orientation_faces_the_feature():
    """Null orientation: device z anti-parallel to the feature normal, device x = feature x."""
    f = Feature.from_normal("f", [10, 20, 30], [0.342, 0, 0.940])
    R = device_orientation(f.rotation, [0, 0, 0])
    np.testing.assert_allclose(R[:, 2], -f.normal, atol=1e-12)
    np.testing.assert_allclose(R[:, 0], f.rotation[:, 0], atol=1e-12)
    np.testing.assert_allclose(NULL_ORIENTATION, rot_x(180), atol=1e-12)
    assert incidence_angle(f.normal, R[:, 2]) == pytest.approx(0.0, abs=1e-6)


def test_feature_z_is_outward_normal_and_viewpoint_is_on_that_side():
    f = Feature.from_normal("f", [0, 0, 0], [0, 0, 1], length=10)
    np.testing.assert_allclose(f.rotation[:, 2], [0, 0, 1])
    s = comet_pro_ae(projector=False)
    R = device_orientation(f.rotation, [0, 0, 0])
    p = ideal_position(s, "s1", f.position, R)
    assert p[2] > 0  # the textbook viewpoint lies above the surface, on the normal's side
    np.testing.assert_allclose(p[:2], [0, 0], atol=1e-9)
    assert p[2] == pytest.approx(600.0)  # middle working distance of s1 (400..800)
    assert check_viewpoint(s, f, make_transform(R, p)).ok[0]


def test_device_z_is_viewing_direction_x_width():
    """A point at +x of the optical axis (device frame) is seen only while within half the
    width: the frustum is wide along x and short along y."""
    s = comet_pro_ae(projector=False)
    A, b = s.device("s1").frustum.halfspaces
    inside = lambda y: np.all(A @ y <= b)  # noqa: E731
    assert inside([290, 0, 600]) and not inside([0, 290, 600])
    assert inside([0, 0, 450]) and not inside([0, 0, -450])


def test_incidence_angle_matches_tilt():
    f = Feature.from_euler("f", [0, 0, 0])
    for beta in (0, 10, 30, 60):
        R = device_orientation(f.rotation, [0, beta, 0])
        assert incidence_angle(f.normal, R[:, 2]) == pytest.approx(beta, abs=1e-9)
    R = device_orientation(f.rotation, [170, 5, 45])  # alpha_z does not change the incidence
    R0 = device_orientation(f.rotation, [0, 5, 45])
    assert incidence_angle(f.normal, R[:, 2]) == pytest.approx(incidence_angle(f.normal, R0[:, 2]))


def test_frame_from_normal_orthonormal(rng):
    for n in rng.normal(size=(50, 3)):
        R = frame_from_normal(n)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], n / np.linalg.norm(n), atol=1e-12)


def test_quat_xyzw_matches_scipy_including_half_turns():
    from scipy.spatial.transform import Rotation

    R = list(Rotation.random(2000, random_state=1).as_matrix())
    for axis in np.eye(3):                                   # every Shepperd branch: half turns, identity
        R.append(Rotation.from_rotvec(np.pi * axis).as_matrix())
        R.append(Rotation.from_rotvec((np.pi - 1e-9) * axis).as_matrix())
    R.append(Rotation.from_rotvec(np.pi * np.array([1.0, 1.0, 0.0]) / np.sqrt(2)).as_matrix())
    R.append(np.eye(3))
    for M in R:
        q = np.array(quat_xyzw(M))
        ref = Rotation.from_matrix(M).as_quat()
        assert abs(np.linalg.norm(q) - 1) < 1e-12
        assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-9
