"""C6 over orientation sets and certified ranges: a shadow that does not depend on the
orientation is made once, and the holes of devices whose origin moves with the orientation
are swept over the continuous range (checked by ray casting, trimesh + embree, at 10^4 random
orientations of the range, lens and TCP frames)."""
import numpy as np
import pytest

from cspace_gym import Feature, OrientationRange, comet_pro_ae, world_rotations
from cspace_gym.bodies import box_mesh, icosahedron_mesh, make_body
from cspace_gym.cspace import CSpace
from cspace_gym.integrate import integrate
from cspace_gym.orientation import RangeGrid
from cspace_gym.spaces import c3_space
from cspace_gym.spaces.occlusion import line_of_sight_clear, occlusion_holes
from cspace_gym.transforms import make_transform, pose

STEP = 5.0
BOX = OrientationRange(np.array([-5.0, 5.0, -5.0]), np.array([5.0, 25.0, 5.0]))   # beta_y 15 +- 10 deg


@pytest.fixture(scope="module")
def sensor():
    return comet_pro_ae()


@pytest.fixture(scope="module")
def f1():
    return Feature.from_euler("f1", [0, 0, 0], length=50.0)


@pytest.fixture(scope="module")
def bodies():
    plate = make_body("plate", box_mesh([400, 400, 20])).transformed(pose([0, 0, -10]))
    kappa1 = make_body("kappa1", icosahedron_mesh(14.0)).transformed(pose([-67.5, 0, 240]))
    kappa2 = make_body("kappa2", box_mesh([30, 30, 30])).transformed(pose([150, 20, 200]))
    return [plate, kappa1, kappa2]


def _hole_keys(holes):
    return {(np.round(h.A, 9).tobytes(), np.round(h.b, 6).tobytes()) for h in holes}


def test_orientation_independent_shadows_made_once(sensor, f1, bodies):
    """The reference device's shadows with lens positioning do not depend on the orientation:
    a 125-orientation set gives exactly the holes of one orientation (not 125 copies); the
    projector's differ per orientation and stay one per orientation (and identical holes are
    returned once)."""
    R = world_rotations(f1.rotation, BOX.grid(5.0))
    conv = c3_space(sensor, f1, R[:1]).convex
    many, one = CSpace(conv, R), CSpace(conv, R[:1])
    info: dict = {}
    h_many = occlusion_holes(many, sensor, f1, bodies, devices=["s1"], info=info)
    h_one = occlusion_holes(one, sensor, f1, bodies, devices=["s1"])
    assert len(h_many) == len(h_one) > 0
    assert _hole_keys(h_many) == _hole_keys(h_one)
    h_proj = occlusion_holes(many, sensor, f1, bodies, devices=["s2"])
    h_proj1 = occlusion_holes(one, sensor, f1, bodies, devices=["s2"])
    assert len(h_proj) > 5 * len(h_proj1)
    # the same device twice: every hole would repeat; it is returned once
    twice: dict = {}
    assert len(occlusion_holes(one, sensor, f1, bodies, devices=["s1", "s1"], info=twice)) == len(h_one)
    assert twice["duplicates"] == len(h_one)


def _near_holes(space, p, k):
    """The k positions of p closest to a hole's boundary (largest hole slack below 0)."""
    s = np.max([h.slack(p) for h in space.holes], axis=0)
    return p[np.argsort(-s)[:k]]


@pytest.mark.parametrize("frame", [None, "tcp"])
def test_range_holes_sound_for_every_orientation(sensor, f1, bodies, frame, rng):
    """10^4 random orientations of the range: every sampled position of the certified joint
    space (half of them the closest of 1 000 samples to a hole) is clear for every device
    (camera and projector) by ray casting."""
    R = world_rotations(f1.rotation, BOX.grid(STEP))
    res = integrate(sensor, [f1], R, bodies=bodies, frame=frame, certify=(BOX, STEP), volumes=False)
    space = res.space()
    assert space.holes and not res.is_empty
    cand = space.sample(1000, rng)
    p = np.vstack([_near_holes(space, cand, 10), cand[:10]])
    R_P = world_rotations(f1.rotation, BOX.sample(10_000, rng)) @ sensor.frame_offset(space.frame)[:3, :3]
    idx = np.stack(np.meshgrid(np.arange(len(p)), np.arange(len(R_P)), indexing="ij"), -1).reshape(-1, 2)
    clear = line_of_sight_clear(sensor, [f1], make_transform(R_P[idx[:, 1]], p[idx[:, 0]]), bodies,
                                frame=space.frame)
    assert clear.all(), f"{(~clear).sum()} of {len(clear)} position-orientation pairs occluded"


def test_node_holes_alone_fail_between_nodes(sensor, f1, bodies, rng):
    """Why the sweep: with the holes of the grid nodes only (TCP frame, where every device
    origin moves with the orientation) some free positions are occluded at orientations of the
    range between the nodes; the swept holes remove them."""
    R = world_rotations(f1.rotation, BOX.grid(5.0))
    grid = RangeGrid(BOX, 5.0, f1.rotation)
    conv = c3_space(sensor, f1, R[:1], frame="tcp").convex
    space = CSpace(conv, R @ sensor.frame_offset("tcp")[:3, :3], frame="tcp")
    nodes = space.subtract(*occlusion_holes(space, sensor, f1, bodies))
    swept = space.subtract(*occlusion_holes(space, sensor, f1, bodies, orientations=grid))
    p = nodes.sample(1000, rng)
    only_nodes = p[~swept.contains(p)]
    assert len(only_nodes) > 0
    R_P = world_rotations(f1.rotation, BOX.sample(1000, rng)) @ sensor.frame_offset("tcp")[:3, :3]
    q = only_nodes[:20]
    idx = np.stack(np.meshgrid(np.arange(len(q)), np.arange(len(R_P)), indexing="ij"), -1).reshape(-1, 2)
    clear = line_of_sight_clear(sensor, [f1], make_transform(R_P[idx[:, 1]], q[idx[:, 0]]), bodies, frame="tcp")
    occluded = ~clear.reshape(len(q), len(R_P)).all(axis=1)
    assert occluded.any()


def test_range_argument_errors(sensor, f1, bodies):
    R = world_rotations(f1.rotation, BOX.grid(STEP))
    space = c3_space(sensor, f1, R[:1])
    with pytest.raises(ValueError, match="RangeGrid"):
        occlusion_holes(space, sensor, f1, bodies, orientations=(BOX, STEP))
    with pytest.raises(ValueError, match="sweep_tolerance"):
        occlusion_holes(space, sensor, f1, bodies, orientations=RangeGrid(BOX, STEP, f1.rotation), sweep_tolerance=0)
    with pytest.raises(ValueError, match="not the grid"):
        integrate(sensor, [f1], R[::-1], bodies=bodies, certify=(BOX, STEP))


def test_swept_triangle_shadow_is_the_hull_of_its_shifted_corners():
    """The swept triangle shadow written down from its Minkowski-sum facet directions equals
    the qhull hull of the shadow's corners shifted by the offsets' principal box (eps 0) and
    contains it grown by eps (eps > 0), also for a flat set of offsets."""
    from cspace_gym.polytope import Polytope
    from cspace_gym.spaces.triangle_shadows import _cover_corners, _swept_box_holes, shadow_rows

    rng = np.random.default_rng(3)
    for trial in range(12):
        g = rng.normal(size=3) * 10
        T3 = g + np.array([0, 0, 50.0]) + rng.normal(size=(1, 3, 3)) * 10
        n = np.cross(T3[0, 1] - T3[0, 0], T3[0, 2] - T3[0, 0])
        n *= np.sign(n @ (g - T3[0, 0])) / np.linalg.norm(n)
        A, _ = shadow_rows(g, T3, n[None], np.array([3.0]))
        corners = np.concatenate([T3, g + 3.0 * (T3 - g)], axis=1)
        off = rng.normal(size=(20, 3)) * rng.uniform(0.1, 20, 3)
        off[:, 2] *= trial % 2                                     # every other set flat
        hull = Polytope.from_points((corners[0][:, None, :] - _cover_corners(off)[None]).reshape(-1, 3))
        V = hull.vertices
        X = rng.uniform(V.min(axis=0) - 3, V.max(axis=0) + 3, (20_000, 3))
        d = hull.slack(X)
        exact = _swept_box_holes(g, T3, corners, A, off, 0.0)[0]
        far = np.abs(d) > 1e-7
        assert np.array_equal(exact.contains(X)[far], (d >= 0)[far])
        grown = _swept_box_holes(g, T3, corners, A, off, 0.5)[0]
        assert grown.contains(X[d >= 0]).all()
        assert not grown.contains(X[d < -0.5 - 1e-6]).any()        # every facet of the hull is a row, moved by eps
