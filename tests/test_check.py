"""The pointwise check agrees with C-space membership, and sampled poses pass it."""
import numpy as np
import pytest

from cspace_gym import Feature, check_viewpoint, world_rotations
from cspace_gym.spaces import c1_space, c2_space, c3_space, c4_space, c5_space, c7_space, c9_space
from cspace_gym.sensor import comet_pro_ae
from cspace_gym.transforms import make_transform

F2 = Feature.from_euler("f2", [75, 150, 20], [0, 20, 0], length=20)


def _cases(s1, comet, f0, f1):
    """(name, sensor, features, space, check kwargs) for every kind of C-space."""
    comet_lim = comet_pro_ae(projector_depth_limits=(450, None))
    R1 = world_rotations(f1.rotation, [[12, 6, -8]])
    Rset = world_rotations(f1.rotation, [[a, b, 0] for a in (-10, 0, 10) for b in (-5, 0, 5)])
    err = np.array([7.0, 7.0, 5.0])
    return [
        ("C1", s1, [f0], c1_space(s1, f0.position, R1[0]), {}),
        ("C1-tcp", s1, [f0], c1_space(s1, f0.position, R1[0], frame="tcp"), {"frame": "tcp"}),
        ("C2", s1, [f0], c2_space(s1, f0.position, Rset), {}),
        ("C3", s1, [f1], c3_space(s1, f1, R1), {}),
        ("C4", s1, [f1], c4_space(s1, f1, R1, error=err), {"kinematic_error": err}),
        ("C5", comet_lim, [f1], c5_space(comet_lim, f1, R1, device="s2"), {"devices": ["s2"]}),
        ("C7", comet_lim, [f1], c7_space(comet_lim, [f1], R1), {}),
        ("C7-tcp", comet_lim, [f1], c7_space(comet_lim, [f1], R1, frame="tcp"), {"frame": "tcp"}),
        ("C9", s1, [f1, F2], c9_space(s1, [f1, F2], R1), {}),
    ]


@pytest.fixture(scope="module")
def cases(s1, comet, f0, f1):
    return _cases(s1, comet, f0, f1)


def test_contains_equals_pointwise_check(cases):
    rng = np.random.default_rng(7)
    for name, sensor, feats, space, kw in cases:
        V = space.vertices
        lo, hi = V.min(0), V.max(0)
        pad = 0.15 * (hi - lo)
        pts = rng.uniform(lo - pad, hi + pad, size=(10_000, 3))
        inside = space.contains(pts)
        ok = np.ones(len(pts), bool)
        near = np.zeros(len(pts), bool)
        for R in space.rotations:
            chk = check_viewpoint(sensor, feats, make_transform(np.broadcast_to(R, (len(pts), 3, 3)), pts), **kw)
            ok &= chk.ok
            near |= np.abs(chk.margin) < 1e-6
        assert 0.05 < inside.mean() < 0.95, name  # both sides are exercised
        assert np.array_equal(inside[~near], ok[~near]), name


def test_samples_pass_pointwise_check(cases):
    rng = np.random.default_rng(11)
    for name, sensor, feats, space, kw in cases:
        P = space.sample(10_000, rng)
        for R in space.rotations:
            chk = check_viewpoint(sensor, feats, make_transform(np.broadcast_to(R, (len(P), 3, 3)), P), **kw)
            assert chk.margin.min() >= -1e-9, name


def test_sampling_is_uniform_in_volume(s1, f1):
    """Share of samples in a sub-box equals its share of the volume (chi-square-free check:
    binomial 5-sigma bound)."""
    R = world_rotations(f1.rotation, [[0, 0, 0]])
    space = c3_space(s1, f1, R)
    from cspace_gym.polytope import Polytope

    V = space.vertices
    mid = (V.min(0) + V.max(0)) / 2
    sub = space.convex.intersect(Polytope.box(V.min(0) - 1, mid))
    share = sub.volume / space.volume
    n = 200_000
    got = sub.contains(space.sample(n, np.random.default_rng(3))).mean()
    assert abs(got - share) < 5 * np.sqrt(share * (1 - share) / n)


def test_sampling_is_deterministic(s1, f1):
    space = c3_space(s1, f1, world_rotations(f1.rotation, [[5, 5, 5]]))
    a = space.sample(100, np.random.default_rng(42))
    b = space.sample(100, np.random.default_rng(42))
    c = space.sample(100, np.random.default_rng(43))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    pa = space.sample_poses(10, np.random.default_rng(1))
    assert np.array_equal(pa, space.sample_poses(10, np.random.default_rng(1)))


def test_check_reports_the_violated_constraint(comet, f1):
    comet_lim = comet_pro_ae(projector_depth_limits=(450, None))
    R = world_rotations(f1.rotation, [[0, 0, 0]])[0]
    # 410 mm above f1: inside s1 (400..800), but s2 (tilted, offset) sees f1 at ~443 mm < 450
    chk = check_viewpoint(comet_lim, f1, make_transform(R, [0, 0, 410]), devices=["s1", "s2"])
    assert chk.constraints["frustum[s1]"][0]
    assert "depth[s2]" in chk.violated(0)
    # pointing away: every device misses
    away = check_viewpoint(comet_lim, f1, make_transform(R @ np.diag([1, -1, -1]), [0, 0, 600]))
    assert {"frustum[s1]", "frustum[s2]"} <= set(away.violated(0))


def test_incidence_constraint():
    from cspace_gym import ImagingDevice, Sensor

    base = comet_pro_ae(projector=False).devices[0]
    s = Sensor([ImagingDevice("s1", base.frustum, max_incidence=45)])
    f = Feature.from_euler("f", [0, 0, 0])
    for beta, ok in ((30, True), (50, False)):
        R = world_rotations(f.rotation, [[0, beta, 0]])[0]
        from cspace_gym.spaces import ideal_position

        p = ideal_position(s, "s1", f.position, R)
        chk = check_viewpoint(s, f, make_transform(R, p))
        assert chk.constraints["incidence[s1]"][0] == ok
        assert chk.margins["incidence[s1]"][0] == pytest.approx(45 - beta)


def test_check_reports_occlusion_per_device(f1):
    """C6 in the pointwise check: a box on the camera's line of sight hides f1 from s1 only."""
    import trimesh

    from cspace_gym.bodies import make_body

    s = comet_pro_ae()
    R = world_rotations(f1.rotation, [[0, 0, 0]])[0]
    T = make_transform(R, [0, 0, 600])
    box = make_body("box", trimesh.creation.box([40, 40, 10]).apply_translation([0, 0, 300]))
    chk = check_viewpoint(s, f1, T, bodies=[box])
    assert chk.violated(0) == ["occlusion[s1]"]
    assert check_viewpoint(s, f1, T).ok[0]
