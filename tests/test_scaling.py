"""The paper's scaling vectors against the exact spaces (see cspace_gym.spaces.scaling).

Where they agree the vertex sets coincide; where they differ the tests pin down how."""
import numpy as np
import pytest

from cspace_gym import Feature, check_viewpoint, world_rotations
from cspace_gym.spaces import c3_scaling, c3_space, c4_scaling, c4_space, c5_scaling, c5_space
from cspace_gym.spaces.scaling import paper_vertex_order
from cspace_gym.sensor import ImagingDevice, Sensor


def _overlap(a, b):
    inter = a.convex.intersect(b.convex).volume
    return inter / a.volume, inter / b.volume


@pytest.mark.parametrize("euler", [[0, 0, 0], [15, 0, 0], [-40, 0, 0], [0, 20, 0], [0, -20, 0],
                                   [0, 0, 30], [0, 0, -30], [0, 35, 0], [0, 0, 12]])
def test_table_scaling_equals_exact_for_single_axis_rotations(s1_8, f1, euler):
    """Null rotation (Eq. V-CV3-null-rotation-scaling), rotation about z (Eq. CV3-zRot) and the
    table "Scaling factors" for x or y: identical to the exact C3 (8-vertex frustum)."""
    R = world_rotations(f1.rotation, [euler])[0]
    exact, paper = c3_space(s1_8, f1, R), c3_scaling(s1_8, f1, euler)
    a, b = _overlap(exact, paper)
    assert a == pytest.approx(1.0, abs=1e-9) and b == pytest.approx(1.0, abs=1e-9)


def test_pocket_rule_equals_exact(s1_8, f1_pocket):
    R = world_rotations(f1_pocket.rotation, [[0, 0, 0]])[0]
    a, b = _overlap(c3_space(s1_8, f1_pocket, R), c3_scaling(s1_8, f1_pocket, [0, 0, 0]))
    assert a == pytest.approx(1.0, abs=1e-9) and b == pytest.approx(1.0, abs=1e-9)


def test_convex_feature_rule_is_conservative_not_exact(s1_8):
    """Difference kept on purpose: for a convex 3D feature the paper also moves the front
    vertices laterally by h tan(fov/2); the exact space is about 5 % larger."""
    f = Feature.from_euler("cube", [0, 0, 0], length=40, height=40, kind="convex")
    R = world_rotations(f.rotation, [[0, 0, 0]])[0]
    exact, paper = c3_space(s1_8, f, R), c3_scaling(s1_8, f, [0, 0, 0])
    in_exact, in_paper = _overlap(exact, paper)
    assert in_paper == pytest.approx(1.0, abs=1e-9)  # paper space inside the exact one
    assert 0.90 < in_exact < 0.99  # but smaller


def test_scaling_rejects_multi_axis_rotation(s1_8, f1):
    with pytest.raises(ValueError, match="one axis only"):
        c3_scaling(s1_8, f1, [10, 10, 0])


def test_c4_uniform_delta_is_not_conservative(s1_8, f0, rng):
    """Difference kept on purpose: the paper's C4 (every vertex moved by the error per axis)
    keeps positions near its far vertices from which a depth error within the box pushes
    the feature out of the frustum; the exact erosion does not."""
    e = np.array([70.0, 70.0, 50.0])
    R = world_rotations(f0.rotation, [[0, 0, 0]])[0]
    exact, paper = c4_space(s1_8, f0, R, error=e), c4_scaling(s1_8, f0.position, R, e)
    in_exact, in_paper = _overlap(exact, paper)
    assert in_exact == pytest.approx(1.0, abs=1e-9) and in_paper < 0.9
    # a position of the paper's space outside the exact one fails for some error in the box
    pts = paper.convex.sample(20_000, rng)
    bad = pts[~exact.contains(pts)][:50]
    assert len(bad)
    corners = np.array(np.meshgrid(*[[-1, 1]] * 3, indexing="ij")).reshape(3, -1).T * e
    fails = 0
    for p in bad:
        moved = paper.poses(p + corners @ R.T)
        fails += not check_viewpoint(s1_8, f0, moved).ok.all()
    assert fails == len(bad)


def test_c5_scaling_equals_exact(f0):
    from cspace_gym.frustum import Frustum

    dev = ImagingDevice("s2", Frustum.from_planes([[200, 284, 160], [1000, 1422, 800]]), depth_limits=(500, 700))
    s = Sensor([dev])
    R = world_rotations(f0.rotation, [[0, 0, 0]])[0]
    a, b = _overlap(c5_space(s, f0, R), c5_scaling(s, f0.position, R))
    assert a == pytest.approx(1.0, abs=1e-9) and b == pytest.approx(1.0, abs=1e-9)


def test_paper_vertex_order_is_a_permutation():
    assert sorted(paper_vertex_order().tolist()) == list(range(8))
