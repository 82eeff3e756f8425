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
