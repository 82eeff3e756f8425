"""C1 (paper Eq. C-C-1): three characterisations agree; the paper's verification case."""
import numpy as np
import pytest

from cspace_gym import check_viewpoint, world_rotations
from cspace_gym.spaces import c1_extreme_viewpoints, c1_homeomorphism, c1_space


def _same_vertex_set(a, b, tol=1e-7):
    assert len(a) == len(b)
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    assert np.all(d.min(axis=1) < tol) and np.all(d.min(axis=0) < tol)


@pytest.mark.parametrize("frame", ["s1", "tcp"])
@pytest.mark.parametrize("euler", [[170, 5, 45], [0, 0, 0], [180, -25, 0], [-30, 12, -7]])
def test_three_characterisations_give_the_same_polytope(s1_8, f0, frame, euler):
    R = world_rotations(f0.rotation, [euler])[0]
    halfspace = c1_space(s1_8, f0.position, R, frame=frame)
    poses, extreme = c1_extreme_viewpoints(s1_8, f0.position, R, frame=frame)
    homeo = c1_homeomorphism(s1_8, f0.position, R, frame=frame)
    assert len(halfspace.vertices) == 8
    _same_vertex_set(halfspace.vertices, extreme.vertices)
    _same_vertex_set(homeo.vertices, extreme.vertices)
    _same_vertex_set(poses[:, :3, 3], halfspace.vertices)
    assert halfspace.volume == pytest.approx(homeo.volume, rel=1e-12)
    assert halfspace.volume == pytest.approx(s1_8.device("s1").frustum.volume, rel=1e-9)  # a reflection keeps volume


def test_paper_c1_case_f0_inside_frustum_at_all_extreme_viewpoints(s1_8, f0):
    """Paper: C1 for f0, s1, r = (alpha_z=170, beta_y=5, gamma_x=45): f0 lies in the frustum
    at all 8 extreme viewpoints."""
    R = world_rotations(f0.rotation, [[170, 5, 45]])[0]
    poses, space = c1_extreme_viewpoints(s1_8, f0.position, R)
    assert len(poses) == 8
    chk = check_viewpoint(s1_8, f0, poses)
    assert np.all(chk.margins["frustum[s1]"] >= -1e-9)
    # and they are extreme: a small step outwards from the centre loses f0
    c = space.vertices.mean(axis=0)
    out = poses.copy()
    out[:, :3, 3] = c + (poses[:, :3, 3] - c) * 1.001
    assert not check_viewpoint(s1_8, f0, out).ok.any()


def test_twelve_vertex_c1_extreme_viewpoints_see_f0(s1, f0):
    """The datasheet (12-vertex) frustum: every vertex of the halfspace C1 sees f0; the
    vertex methods give the hull of the 12 reflected vertices, a superset. s1's middle
    plane is pinched (196 mm half height where the near-far line gives 196.5), so its
    reflected vertices fall inside the hull of the other 8."""
    R = world_rotations(f0.rotation, [[170, 5, 45]])[0]
    space = c1_space(s1, f0.position, R)
    assert check_viewpoint(s1, f0, space.poses(space.vertices)).margin.min() >= -1e-9
    homeo = c1_homeomorphism(s1, f0.position, R)
    assert len(homeo.vertices) == 8
    assert np.all(homeo.convex.contains(space.vertices, tol=1e-6))
    assert space.volume < homeo.volume


def test_tcp_and_lens_frames_differ_by_the_rigid_offset(s1, f0):
    R = world_rotations(f0.rotation, [[10, 5, -3]])[0]
    lens = c1_space(s1, f0.position, R, frame="s1")
    tcp = c1_space(s1, f0.position, R, frame="tcp")
    shifted = lens.translated(R @ s1.tcp, "tcp")
    _same_vertex_set(np.unique(np.round(shifted.vertices, 6), axis=0), np.unique(np.round(tcp.vertices, 6), axis=0),
                     tol=1e-5)


# ---------------------------------------------------------------- orientation-dependent checks
# An extreme viewpoint puts a frustum vertex on the feature point, so "f0 is in the frustum at
# every extreme viewpoint" holds for any rotation. These checks pin the rotation itself.
def _rz(a):
    c, s = np.cos(np.radians(a)), np.sin(np.radians(a))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(b):
    c, s = np.cos(np.radians(b)), np.sin(np.radians(b))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rx(g):
    c, s = np.cos(np.radians(g)), np.sin(np.radians(g))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


#: the paper's 8-vertex s1 frustum, by hand: (+-w/2, +-h/2, d) at 400 and 800 mm
S1_8_VERTICES = np.array([[sx * w / 2, sy * h / 2, d] for d, w, h in ((400, 396, 266), (800, 780, 520))
                          for sx in (-1, 1) for sy in (-1, 1)], float)
#: null orientation (device frame in the feature frame): Rx(180) = diag(1, -1, -1)
RX180 = np.diag([1.0, -1.0, -1.0])


def _hand_extreme_viewpoints(R_device, offset=np.zeros(3)):
    """Lens (or offset-frame) positions putting each frustum vertex on f0 = origin:
    t + R v = 0 -> t = -R v; a frame at ``offset`` in the lens frame sits at t + R offset."""
    return (offset - S1_8_VERTICES) @ R_device.T


def test_c1_extreme_viewpoints_hand_computed_170_5_45(s1_8, f0):
    """Paper C1 case r = (170, 5, 45): the 8 extreme viewpoints, computed by hand from the
    frustum's numbers and R = Rx(180) Rz(170) Ry(5) Rx(45) (Z-Y-X), in the lens frame."""
    R = RX180 @ _rz(170) @ _ry(5) @ _rx(45)
    expected = _hand_extreme_viewpoints(R)
    # one of them written out (R rounded: rows (-0.98106, -0.18348, 0.062096), (-0.172987,
    # 0.685663, -0.707066), (0.087156, -0.704416, -0.704416)): the far (+390, +260, 800) corner
    np.testing.assert_allclose(expected[7], -R @ [390.0, 260.0, 800.0])
    np.testing.assert_allclose(expected[7], [380.6418, 454.8455, 712.6902], atol=1e-4)
    poses, space = c1_extreme_viewpoints(s1_8, f0.position, world_rotations(f0.rotation, [[170, 5, 45]])[0])
    _same_vertex_set(poses[:, :3, 3], expected, tol=1e-9)
    np.testing.assert_allclose(poses[:, :3, :3], np.broadcast_to(R, (8, 3, 3)), atol=1e-12)
    _same_vertex_set(space.vertices, expected)
    _same_vertex_set(c1_space(s1_8, f0.position, R).vertices, expected)


def test_c1_extreme_viewpoints_hand_computed_tcp_frame(s1_8, f0):
    """The same case in the TCP frame: the TCP is (0, 0, 602) in the lens frame, so each TCP
    extreme viewpoint is R ((0, 0, 602) - v)."""
    R = RX180 @ _rz(170) @ _ry(5) @ _rx(45)
    expected = _hand_extreme_viewpoints(R, offset=np.array([0.0, 0.0, 602.0]))
    np.testing.assert_allclose(expected[7], [418.0233, 29.1919, 288.6318], atol=1e-4)
    R_lib = world_rotations(f0.rotation, [[170, 5, 45]])[0]
    poses, space = c1_extreme_viewpoints(s1_8, f0.position, R_lib, frame="tcp")
    _same_vertex_set(poses[:, :3, 3], expected, tol=1e-9)
    np.testing.assert_allclose(poses[:, :3, :3], np.broadcast_to(R, (8, 3, 3)), atol=1e-12)
    _same_vertex_set(c1_space(s1_8, f0.position, R_lib, frame="tcp").vertices, expected)


@pytest.mark.parametrize("wrong", ["identity", "x-y-z", "y-x-z", "z-x-y", "transposed", "no null orientation"])
def test_wrong_rotation_conventions_give_other_viewpoints(s1_8, f0, wrong):
    """A wrong Euler order (or a dropped rotation) gives other extreme viewpoints: the library's
    world rotation for (170, 5, 45) is Z-Y-X after the null orientation, and nothing else."""
    a, b, g = 170, 5, 45
    R_wrong = {"identity": np.eye(3), "x-y-z": RX180 @ _rx(g) @ _ry(b) @ _rz(a),
               "y-x-z": RX180 @ _ry(b) @ _rx(g) @ _rz(a), "z-x-y": RX180 @ _rz(a) @ _rx(g) @ _ry(b),
               "transposed": RX180 @ (_rz(a) @ _ry(b) @ _rx(g)).T,
               "no null orientation": _rz(a) @ _ry(b) @ _rx(g)}[wrong]
    R = world_rotations(f0.rotation, [[a, b, g]])[0]
    poses, _ = c1_extreme_viewpoints(s1_8, f0.position, R)
    wrong_pts = _hand_extreme_viewpoints(R_wrong)
    d = np.linalg.norm(poses[:, None, :3, 3] - wrong_pts[None], axis=-1)
    assert d.min(axis=1).max() > 1.0         # some viewpoint is > 1 mm from every wrong one (tol 1e-9)
    np.testing.assert_allclose(R, RX180 @ _rz(a) @ _ry(b) @ _rx(g), atol=1e-12)
