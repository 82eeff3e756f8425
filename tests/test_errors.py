"""C4 kinematic error (exact erosion) and C5 sensor accuracy (depth limits)."""
import numpy as np
import pytest

from cspace_gym import check_viewpoint, world_rotations
from cspace_gym.sensor import comet_pro_ae
from cspace_gym.spaces import c3_space, c4_space, c5_space


def test_c4_positions_survive_every_error_in_the_box(s1, f1, rng):
    e = np.array([20.0, 15.0, 10.0])
    R = world_rotations(f1.rotation, [[30, 8, -12]])[0]
    space = c4_space(s1, f1, R, error=e)
    assert 0 < space.volume < c3_space(s1, f1, R).volume
    P = space.sample(300, rng)
    corners = np.array(np.meshgrid(*[[-1, 1]] * 3, indexing="ij")).reshape(3, -1).T * e
    inner = rng.uniform(-1, 1, (50, 3)) * e
    for d in np.vstack([corners, inner]):
        moved = space.poses(P + d @ R.T)   # error along the sensor axes
        assert check_viewpoint(s1, f1, moved).margin.min() >= -1e-9


def test_c4_is_tight(s1, f1):
    """Each vertex of the eroded space fails for some corner of the error box."""
    e = np.array([20.0, 15.0, 10.0])
    R = world_rotations(f1.rotation, [[30, 8, -12]])[0]
    space = c4_space(s1, f1, R, error=e)
    corners = np.array(np.meshgrid(*[[-1, 1]] * 3, indexing="ij")).reshape(3, -1).T * e * 1.01
    for v in space.vertices:
        assert check_viewpoint(s1, f1, space.poses(v + corners @ R.T)).margin.min() < 0


def test_c4_uses_sensor_default_and_needs_an_error(f1):
    s = comet_pro_ae(projector=False)
    R = world_rotations(f1.rotation, [[0, 0, 0]])[0]
    with pytest.raises(ValueError, match="no kinematic error"):
        c4_space(s, f1, R)


def test_c4_too_large_error_gives_an_empty_space(s1, f1):
    R = world_rotations(f1.rotation, [[0, 0, 0]])[0]
    space = c4_space(s1, f1, R, error=[400, 400, 400])
    assert space.is_empty and space.volume == 0.0
    with pytest.raises(ValueError, match="empty"):
        space.sample(3, np.random.default_rng(0))


def test_c5_depth_limits(f1):
    """Paper C7 case: s2 limited to 500-700 mm; C5 keeps only positions whose s2 depth of
    every surface point is within the limits."""
    s = comet_pro_ae(projector_depth_limits=(500, 700))
    R = world_rotations(f1.rotation, [[0, 0, 0]])[0]
    c3 = c3_space(s, f1, R, device="s2")
    c5 = c5_space(s, f1, R, device="s2")
    assert 0 < c5.volume < c3.volume
    P = c5.sample(2000, np.random.default_rng(5))
    chk = check_viewpoint(s, f1, c5.poses(P), devices=["s2"])
    assert chk.margins["depth[s2]"].min() >= -1e-9
