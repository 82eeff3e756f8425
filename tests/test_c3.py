"""C3 feature geometry (paper Eq. CV3), exact for any orientation: the paper's cases."""
import numpy as np
import pytest

from cspace_gym import Feature, check_viewpoint, world_rotations
from cspace_gym.spaces import c3_space


@pytest.mark.parametrize("sensor_name", ["s1_8", "s1"])
@pytest.mark.parametrize("case", ["f1_gamma30", "f1_alpha15", "pocket_null"])
def test_paper_c3_cases_every_surface_point_in_frustum_at_extreme_viewpoints(request, sensor_name, case):
    """Paper: f1 with gamma_x = 30, f1 with alpha_z = 15 and the pocket f1* at null rotation:
    every surface point lies in the frustum at all extreme viewpoints of C3, and the feature
    touches the frustum border there (the viewpoints are extreme)."""
    sensor = request.getfixturevalue(sensor_name)
    if case == "pocket_null":
        feat, euler = request.getfixturevalue("f1_pocket"), [0, 0, 0]
    else:
        feat = request.getfixturevalue("f1")
        euler = [0, 0, 30] if case == "f1_gamma30" else [15, 0, 0]
    R = world_rotations(feat.rotation, [euler])[0]
    space = c3_space(sensor, feat, R)
    V = space.vertices
    if sensor_name == "s1_8":
        assert len(V) == 8
    chk = check_viewpoint(sensor, feat, space.poses(V))
    assert chk.margins["frustum[s1]"].min() >= -1e-9
    assert np.all(np.abs(chk.margins["frustum[s1]"]) < 1e-6)  # on the border: extreme


def test_exact_c3_is_intersection_of_point_c1s(s1, f1):
    from cspace_gym.spaces import c1_space

    R = world_rotations(f1.rotation, [[20, -10, 7]])[0]
    c3 = c3_space(s1, f1, R)
    parts = [c1_space(s1, g, R) for g in f1.surface_points]
    joint = parts[0].intersect(*parts[1:])
    assert c3.volume == pytest.approx(joint.volume, rel=1e-12)
    assert c3.volume < parts[0].volume


def test_3d_features_use_top_and_bottom_corners():
    pocket = Feature.from_euler("p", [0, 0, 0], length=10, height=4, kind="concave")
    boss = Feature.from_euler("b", [0, 0, 0], length=10, height=4, kind="convex")
    assert len(pocket.surface_points) == 8 and len(boss.surface_points) == 8
    assert pocket.surface_points[:, 2].min() == -4 and boss.surface_points[:, 2].max() == 4


def test_larger_feature_gives_smaller_space(s1):
    R = world_rotations(np.eye(3), [[0, 10, 0]])[0]
    vols = [c3_space(s1, Feature.from_euler("f", [0, 0, 0], length=l), R).volume for l in (0, 20, 50, 100)]
    assert all(a > b for a, b in zip(vols, vols[1:]))
