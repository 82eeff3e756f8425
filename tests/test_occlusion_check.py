"""The per-pose occlusion test (Cyrus-Beck clipping, signed margin) agrees with the exact shadow
C-space (``CSpace.contains``) and with ray casting (``line_of_sight_clear``) away from boundaries."""
import numpy as np
import pytest

from cspace_gym.integrate import integrate
from cspace_gym.scene import load_scene
from cspace_gym.spaces.occlusion import line_of_sight_clear
from cspace_gym.spaces.occlusion_check import OcclusionTest, _max_lower_envelope, occlusion_margins

N = 10_000


@pytest.fixture(scope="module", params=["comet", "academic"])
def case(request):
    sc = load_scene(request.param)
    f = sc.features[0]
    bodies = [sc.object_body, *sc.occluders]
    space = integrate(sc.sensor, [f], sc.rotations("f1"), bodies=bodies, robot=None, volumes=False).space()
    rng = np.random.default_rng(7)
    p = space.convex.sample(N, rng)
    poses = space.poses(p)
    test = OcclusionTest(sc.sensor, [f], bodies)
    return sc, f, bodies, space, p, poses, test


def test_agrees_with_exact_cspace(case):
    sc, f, bodies, space, p, poses, test = case
    clear = test.clear(poses)
    inside = space.contains(p)                      # in the convex part: only the holes decide
    hole_slack = np.min([np.abs(h.slack(p)) for h in space.holes], axis=0)
    far = hole_slack > 1e-6
    assert far.mean() > 0.99
    assert np.array_equal(clear[far], inside[far])
    assert 0.05 < (~inside).mean() < 0.95           # occlusion matters in this sample


def test_margin_sign_matches_clipping(case):
    *_, poses, test = case
    m = test.margins(poses)
    h = test.hidden(poses)
    for d in m:
        assert np.array_equal(m[d] <= 0, h[d]) or np.mean((m[d] <= 0) == h[d]) > 0.9999
        assert np.all(np.isfinite(m[d]))


def test_agrees_with_ray_casting(case):
    sc, f, bodies, space, p, poses, test = case
    los = line_of_sight_clear(sc.sensor, [f], poses, bodies)
    seg = np.stack([test.segment_margins(o) for o in
                    [(poses @ sc.sensor.device_in_reference(d))[:, :3, 3] for d in sc.sensor.device_names]], 1)
    far = np.all(np.abs(seg) > 0.25, axis=(1, 2)) | np.any(seg < -0.25, axis=(1, 2))
    assert far.mean() > 0.5
    assert np.array_equal(test.clear(poses)[far], los[far])


def test_margin_values():
    """Penetration depth of a segment through a unit-normal cube, against hand values."""
    from cspace_gym.bodies import box_mesh, make_body
    from cspace_gym.feature import Feature
    from cspace_gym.sensor import comet_pro_ae
    from cspace_gym.transforms import pose

    sensor = comet_pro_ae(projector=False)
    f = Feature.from_euler("g", [0, 0, 0], length=0.0)
    cube = make_body("c", box_mesh([20, 20, 20])).transformed(pose([0, 0, 300]))
    up = pose([0, 0, 600], [0, 180, 0])                 # on the axis, looking down at g
    side = pose([15, 0, 600], [0, 180, 0])              # a slanted line of sight through the cube
    far = pose([40, 0, 600], [0, 180, 0])
    m = occlusion_margins(sensor, [f], np.stack([up, side, far]), [cube])["s1"]
    assert m[0] == pytest.approx(-10.0, abs=1e-9)      # through the centre: 10 mm inside every face
    # x = 15 s, z = 600 s: depth min(10 - 15 s, 10 - (300 - 600 s)) is largest at s = 300 / 615
    assert m[1] == pytest.approx(-(10 - 15 * 300 / 615), abs=1e-9)
    assert m[2] > 0


def _brute_max_lower_envelope(num, den, t, rows=20):
    """max over the grid ``t`` of min_k (num[:, k] - t den[:, k]), evaluated on the grid: a
    running minimum over k, ``rows`` rows at a time (the same values as one (rows, t, k)
    array, without its 2 GB temporary)."""
    out = np.empty(len(num))
    for i in range(0, len(num), rows):
        n, d = num[i:i + rows], den[i:i + rows]
        env = n[:, None, 0] - t[None] * d[:, None, 0]
        for k in range(1, n.shape[1]):
            np.minimum(env, n[:, None, k] - t[None] * d[:, None, k], out=env)
        out[i:i + rows] = env.max(axis=1)
    return out


def test_lower_envelope_bruteforce():
    rng = np.random.default_rng(0)
    num, den = rng.normal(size=(200, 7)), rng.normal(size=(200, 7)) * 3
    t = np.linspace(0, 1, 200_001)
    brute = _brute_max_lower_envelope(num, den, t)
    assert np.allclose(_max_lower_envelope(num, den), brute, atol=1e-4)


def test_inside_a_body_raises():
    from cspace_gym.bodies import box_mesh, make_body
    from cspace_gym.feature import Feature
    from cspace_gym.sensor import comet_pro_ae

    f = Feature.from_euler("g", [0, 0, 0], length=10.0)
    big = make_body("b", box_mesh([100, 100, 100]))
    # the feature's points are inside (and carried by) the box: buried, hidden from everywhere
    t = OcclusionTest(comet_pro_ae(projector=False), [f], [big])
    assert t.buried and not t.clear(np.eye(4)[None])[0]
