"""C6 occlusion space (paper subsection "Occlusion Space", Alg. CV6, Eq. CV6-Difference):
the exact shadow-volume method and the paper's ray grid, checked against ray casting of the
sight lines (trimesh + embree) on positions sampled uniformly from the C-space's convex part."""
import numpy as np
import pytest
import trimesh

from cspace_gym import Feature, comet_pro_ae, world_rotations
from cspace_gym.bodies import Body, box_mesh, icosahedron_mesh, make_body, octahedron_mesh, ray_backend
from cspace_gym.polytope import Polytope
from cspace_gym.spaces import c3_space, c7_space
from cspace_gym.spaces.occlusion import (EMBREE, FLAT_THICKNESS, c6_space, hull_or_thickened, line_of_sight_clear,
                                         occlusion_holes, shadow_polytope)
from cspace_gym.transforms import euler_zyx, make_transform, pose

N = 10_000
BOUNDARY = 1e-3   # mm: samples this close to a hole's facet plane are excluded (embree edge precision)


@pytest.fixture(scope="module")
def f1():
    return Feature.from_euler("f1", [0, 0, 0], length=50.0)


@pytest.fixture(scope="module")
def R15(f1):
    return world_rotations(f1.rotation, [[0, 15, 0]])


@pytest.fixture(scope="module")
def kappa1():
    return make_body("kappa1", icosahedron_mesh(14.0)).transformed(pose([-67.5, 0, 240]))


@pytest.fixture(scope="module")
def bracket():
    """U-shaped bracket (three boxes unioned), non-convex: coacd pieces."""
    parts = [box_mesh([60, 10, 10])]
    for x in (-25, 25):
        b = box_mesh([10, 10, 40])
        b.apply_translation([x, 0, 15])
        parts.append(b)
    return make_body("bracket", trimesh.boolean.union(parts))


def agreement(space, sensor, features, bodies, rng, **kw):
    """Share of samples on which C6 membership and ray casting agree (near-boundary samples
    excluded), the occluded share, and the number excluded. The exact method is conservative
    (pieces cover the body), so it must never declare a ray-cast-occluded sample free."""
    c6 = c6_space(space, sensor, features, bodies, **kw)
    p = space.convex.sample(N, rng)
    near = np.zeros(N, bool)
    for h in c6.holes:
        near |= np.abs(h.slack(p)) < BOUNDARY
    truth = np.ones(N, bool)
    for m in range(len(space.rotations)):
        truth &= line_of_sight_clear(sensor, features, space.poses(p, m), bodies, frame=space.frame,
                                     surface_tolerance=kw.get("surface_tolerance", 0.5))
    free = c6.contains(p)
    ok = free[~near] == truth[~near]
    if kw.get("method", "exact") == "exact":
        assert not (free & ~truth & ~near).any(), "exact C6 declared an occluded position free"
    return ok.mean(), 1 - truth.mean(), int(near.sum()), c6


def test_embree_backend_ran(kappa1, f1, R15):
    s1 = comet_pro_ae(projector=False)
    assert ray_backend(kappa1.intersector) == EMBREE
    c6 = c6_space(c3_space(s1, f1, R15), s1, [f1], [kappa1], method="paper")
    assert c6.meta["occlusion"]["ray_backend"] == [EMBREE]


def test_paper_case_exact(kappa1, f1, R15):
    s1 = comet_pro_ae(projector=False)
    c3 = c3_space(s1, f1, R15)
    agree, occluded, excluded, c6 = agreement(c3, s1, [f1], [kappa1], np.random.default_rng(6))
    print(f"paper C6 case: agreement {agree:.5f}, occluded {occluded:.4f}, excluded {excluded}")
    assert occluded > 0.01
    assert agree >= 0.999
    assert 0 < c6.volume < c3.volume


def test_paper_case_with_projector(kappa1, f1, R15):
    sensor = comet_pro_ae()
    c7 = c7_space(sensor, [f1], R15, accuracy=False)
    agree, occluded, excluded, c6 = agreement(c7, sensor, [f1], [kappa1], np.random.default_rng(7))
    p = c7.convex.sample(2000, np.random.default_rng(8))
    _, per = line_of_sight_clear(sensor, [f1], c7.poses(p), [kappa1], per_device=True)
    print(f"s1+s2: agreement {agree:.5f}, occluded {occluded:.4f}, per device "
          f"{ {k: round(1 - v.mean(), 4) for k, v in per.items()} }")
    assert set(per) == {"s1", "s2"} and all(1 - v.mean() > 0.01 for v in per.values())
    assert (per["s1"] != per["s2"]).any()          # the two devices are occluded differently
    assert occluded > 0.01 and agree >= 0.999
    # s1-only holes are a strict subset of the joint holes
    assert len(c6.holes) > len(occlusion_holes(c7, sensor, [f1], [kappa1], devices=["s1"]))


def test_random_scene_nonconvex(bracket, f1):
    rng = np.random.default_rng(2024)
    assert not bracket.convex and len(bracket.pieces) >= 2
    s1 = comet_pro_ae(projector=False)
    eul = rng.uniform([-10, -10, -10], [10, 10, 10])
    R = world_rotations(f1.rotation, [eul, eul + [0, 5, 0]])       # a space valid for two orientations
    c3 = c3_space(s1, f1, R)
    centre = c3.convex.interior_point()
    T = make_transform(euler_zyx(rng.uniform(-180, 180, 3)), rng.uniform(0.25, 0.45) * centre + rng.uniform(-15, 15, 3))
    body = bracket.transformed(T)
    agree, occluded, excluded, c6 = agreement(c3, s1, [f1], [body], rng)
    print(f"random bracket scene: agreement {agree:.5f}, occluded {occluded:.4f}, excluded {excluded}, "
          f"pieces {len(body.pieces)}, inflation {bracket.info['inflation_mm']:.4f} mm")
    assert occluded > 0.01 and agree >= 0.999


def test_pieces_cover_nonconvex_mesh(bracket):
    pts, _ = trimesh.sample.sample_surface(bracket.mesh, 5000, seed=np.random.default_rng(99))
    inside = np.zeros(len(pts), bool)
    for P in bracket.piece_polytopes:
        inside |= P.contains(pts, tol=1e-9)
    assert inside.all()
    assert bracket.info["pieces_volume"] < 1.05 * bracket.info["mesh_volume"]


def test_hull_decomposition_is_conservative(bracket, f1, R15):
    s1 = comet_pro_ae(projector=False)
    c3 = c3_space(s1, f1, R15)
    T = pose(0.35 * c3.convex.interior_point(), [0, 0, 30])
    hull_body = make_body("bracket hull", bracket.mesh.copy(), decomposition="hull").transformed(T)
    assert len(hull_body.pieces) == 1 and not hull_body.convex
    p = c3.convex.sample(N, np.random.default_rng(3))
    free = c6_space(c3, s1, [f1], [hull_body]).contains(p)
    truth = line_of_sight_clear(s1, [f1], c3.poses(p), [bracket.transformed(T)])
    assert not (free & ~truth).any()                                # never declares an occluded pose free
    assert (~truth).mean() > 0.01


def test_paper_method_miss_rate(kappa1, f1, R15):
    s1 = comet_pro_ae(projector=False)
    c3 = c3_space(s1, f1, R15)
    c6 = c6_space(c3, s1, [f1], [kappa1], method="paper", ray_step_deg=0.5)
    info = c6.meta["occlusion"]
    p = c3.convex.sample(N, np.random.default_rng(11))
    free = c6.contains(p)
    truth = line_of_sight_clear(s1, [f1], c3.poses(p), [kappa1])
    miss = (free & ~truth).sum() / max(1, free.sum())
    over = (~free & truth).sum() / max(1, truth.sum())
    print(f"paper method 0.5 deg: {info['rays']} rays, {info['hits']} hits; miss rate {miss:.4%} of declared-free, "
          f"over-occlusion {over:.4%} of truly free")
    assert info["rays"] > 0 and info["hits"] > 0 and len(c6.holes) >= 1
    # measured here: 0.13 % missed, 1.85 % over-occluded (README); bounds at about twice that
    assert miss < 0.003
    assert over < 0.04


def test_occluder_behind_sensor_changes_nothing(f1, R15):
    s1 = comet_pro_ae(projector=False)
    c3 = c3_space(s1, f1, R15)
    far = c3.convex.interior_point() * 2.5                          # beyond the region, on the sight line
    body = make_body("behind", octahedron_mesh(20.0)).transformed(pose(far))
    for method in ("exact", "paper"):
        c6 = c6_space(c3, s1, [f1], [body], method=method)
        assert c6.volume == pytest.approx(c3.volume, rel=1e-9)
    p = c3.convex.sample(2000, np.random.default_rng(4))
    assert line_of_sight_clear(s1, [f1], c3.poses(p), [body]).all()


def test_carrying_object_does_not_hide_feature(f1, R15):
    s1 = comet_pro_ae(projector=False)
    c3 = c3_space(s1, f1, R15)
    table = box_mesh([400, 400, 50])
    table.apply_translation([0, 0, -25])                            # top face is f1's plane z = 0
    obj = make_body("object", table)
    p = c3.convex.sample(2000, np.random.default_rng(5))
    assert line_of_sight_clear(s1, [f1], c3.poses(p), [obj]).all()
    for method in ("exact", "paper"):
        c6 = c6_space(c3, s1, [f1], [obj], method=method)
        assert c6.contains(p).all()
        assert c6.volume == pytest.approx(c3.volume, rel=1e-9)
    # a conservatively inflated piece containing the lifted point is clipped by the tangent plane
    inflated = Body("inflated", table, (Polytope.box([-201, -201, -51], [201, 201, 1]).vertices,), False)
    info = {}
    holes = occlusion_holes(c3, s1, [f1], [inflated], info=info)
    assert info["clipped"] == 5
    assert c3.subtract(*holes).contains(p).all()


def test_wall_on_the_object_occludes(f1, R15):
    """The carrying object itself may occlude: a wall rising next to the feature."""
    s1 = comet_pro_ae(projector=False)
    c3 = c3_space(s1, f1, R15)
    plate = box_mesh([300, 300, 20])
    plate.apply_translation([0, 0, -10])
    wall = box_mesh([20, 300, 100])
    wall.apply_translation([-60, 0, 40])
    obj = make_body("object with wall", trimesh.boolean.union([plate, wall]))
    agree, occluded, excluded, _ = agreement(c3, s1, [f1], [obj], np.random.default_rng(9))
    print(f"object with wall: agreement {agree:.5f}, occluded {occluded:.4f}, excluded {excluded}")
    assert occluded > 0.01 and agree >= 0.999


def test_degenerate_inputs():
    sq = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]], float)
    with pytest.raises(ValueError, match="span no volume"):
        Polytope.from_points(sq)
    thick = hull_or_thickened(sq)                                   # documented fallback
    assert thick.volume == pytest.approx(100 * FLAT_THICKNESS, rel=1e-6)
    assert thick.contains(sq, tol=1e-12).all()
    assert hull_or_thickened([[1.0, 2, 3]] * 5) is None
    # a flat piece seen edge-on (g in its plane): the shadow is thickened, not lost
    S = shadow_polytope([-10.0, 5, 0], sq, 3.0)
    assert S.contains([[20.0, 5, 0]]).all() and not S.contains([[20.0, 5, 1]]).any()
    flat = trimesh.Trimesh(np.vstack([sq, sq]), [[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6],
                                                 [0, 4, 5], [0, 5, 1], [1, 5, 6], [1, 6, 2],
                                                 [2, 6, 7], [2, 7, 3], [3, 7, 4], [3, 4, 0]], process=False)
    with pytest.raises(ValueError, match="flat"):
        make_body("flat", flat)
    open_box = box_mesh([10, 10, 10])
    open_box.faces = open_box.faces[:-1]
    with pytest.raises(ValueError, match="open.*watertight|not watertight"):
        make_body("open", open_box)
    inverted = box_mesh([10, 10, 10])
    inverted.invert()
    with pytest.raises(ValueError, match="inverted|not a valid volume"):
        make_body("inverted", inverted)
    nan = box_mesh([10, 10, 10])
    nan.vertices[0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        make_body("nan", nan)
    with pytest.raises(ValueError, match="decomposition"):
        make_body("box", box_mesh([1, 1, 1]), decomposition="vhacd")


def test_shapes():
    assert np.allclose(icosahedron_mesh(14.0).edges_unique_length, 14.0)
    assert np.allclose(octahedron_mesh(20.0).edges_unique_length, 20.0)
    b = make_body("b", box_mesh([1, 2, 3]))
    assert b.convex and len(b.pieces) == 1
    moved = b.transformed(pose([1, 2, 3], [10, 20, 30]))
    assert np.allclose(moved.mesh.centroid, [1, 2, 3])
    assert moved.piece_polytopes[0].volume == pytest.approx(6.0)


def test_non_embree_backend_warns(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "trimesh.ray.ray_pyembree", None)   # import now fails
    body = make_body("b", box_mesh([1, 1, 1]))
    with pytest.warns(RuntimeWarning, match="embree"):
        isect = body.intersector
    assert ray_backend(isect) != EMBREE


def test_argument_errors(kappa1, f1, R15):
    s1 = comet_pro_ae(projector=False)
    c3 = c3_space(s1, f1, R15)
    with pytest.raises(ValueError, match="method"):
        occlusion_holes(c3, s1, [f1], [kappa1], method="voxels")
    with pytest.raises(ValueError, match="surface_tolerance"):
        occlusion_holes(c3, s1, [f1], [kappa1], surface_tolerance=-1)
    with pytest.raises(ValueError, match="ray_step_deg"):
        occlusion_holes(c3, s1, [f1], [kappa1], method="paper", ray_step_deg=0)
    with pytest.raises(ValueError, match="Body"):
        occlusion_holes(c3, s1, [f1], [icosahedron_mesh(14.0)])
    assert occlusion_holes(c3, s1, [f1], []) == []
