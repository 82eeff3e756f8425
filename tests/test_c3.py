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


# ---------------------------------------------------------------- orientation-dependent checks
def _r(axis, deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return {"z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]),
            "y": np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]]),
            "x": np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])}[axis]


def _probe_points(space, rng):
    """2000 positions uniform in the space and 2000 in its bounding box grown by 30 %."""
    lo, hi = space.vertices.min(axis=0), space.vertices.max(axis=0)
    return np.vstack([space.convex.sample(2000, rng),
                      rng.uniform(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo), size=(2000, 3))])


def _hand_c3_slack(positions, corners, R):
    """Smallest slack (mm) of the paper's 8-vertex s1 frustum (396 x 266 at 400 mm, 780 x 520 at
    800 mm, written out by hand) over the feature corners, for lens positions (n, 3) and the
    device rotation R: corner g in the device frame is R^T (g - t)."""
    y = np.einsum("ji,nkj->nki", R, corners[None] - positions[:, None])   # (n, k, 3)
    x, yy, z = y[..., 0], y[..., 1], y[..., 2]
    half_w = 198.0 + (z - 400.0) * (390.0 - 198.0) / 400.0
    half_h = 133.0 + (z - 400.0) * (260.0 - 133.0) / 400.0
    slack = np.stack([z - 400.0, 800.0 - z, half_w - np.abs(x), half_h - np.abs(yy)])
    return slack.min(axis=(0, 2))


@pytest.mark.parametrize("euler, order", [((0, 0, 30), "zyx"), ((15, 0, 0), "zyx"), ((20, -10, 7), "zyx")])
def test_c3_membership_against_hand_frustum(s1_8, f1, rng, euler, order):
    """C3 for f1 (paper cases gamma_x = 30, alpha_z = 15, and a general rotation) against a
    membership test written out by hand: R = Rx(180) Rz(a) Ry(b) Rx(g), the four 50 mm corners
    at +-25 mm. 4000 positions around the space; those within 1e-6 mm of the border are left
    out. A dropped or permuted rotation disagrees on a large share (see the next test)."""
    a, b, g = euler
    R = np.diag([1.0, -1.0, -1.0]) @ _r("z", a) @ _r("y", b) @ _r("x", g)
    corners = np.array([[sx * 25.0, sy * 25.0, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    space = c3_space(s1_8, f1, world_rotations(f1.rotation, [list(euler)])[0])
    pts = _probe_points(space, rng)
    slack = _hand_c3_slack(pts, corners, R)
    far = np.abs(slack) > 1e-6
    inside = slack > 0
    assert 0.3 < inside.mean() < 0.8                 # both sides well represented
    assert np.array_equal(space.contains(pts[far]), inside[far])
    _hand_vertex_check = _hand_c3_slack(space.vertices, corners, R)
    assert np.all(np.abs(_hand_vertex_check) < 1e-6)   # every vertex on the hand border


def test_c3_hand_membership_tells_rotations_apart(s1_8, f1, rng):
    """The check above fails for a wrong rotation: for (20, -10, 30) the hand membership under a
    dropped or reordered rotation disagrees with the library's C3 on > 20 % of the probes."""
    R_ok = np.diag([1.0, -1.0, -1.0]) @ _r("z", 20) @ _r("y", -10) @ _r("x", 30)
    wrongs = [np.eye(3), np.diag([1.0, -1.0, -1.0]),                               # dropped
              np.diag([1.0, -1.0, -1.0]) @ _r("x", 30) @ _r("y", -10) @ _r("z", 20),  # x-y-z order
              _r("z", 20) @ _r("y", -10) @ _r("x", 30)]                             # no null orientation
    corners = np.array([[sx * 25.0, sy * 25.0, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    space = c3_space(s1_8, f1, world_rotations(f1.rotation, [[20, -10, 30]])[0])
    pts = _probe_points(space, rng)
    lib = space.contains(pts)
    assert np.mean(lib != (_hand_c3_slack(pts, corners, R_ok) > 0)) < 1e-3
    for R in wrongs:
        assert np.mean(lib != (_hand_c3_slack(pts, corners, R) > 0)) > 0.2
