"""The realistic-scale scene (generated machined plate), exact triangle shadows against ray
casting, the hole index against the plain loop, Monte Carlo volumes and the budgets."""
import json

import numpy as np
import pytest

from cspace_gym import world_rotations
from cspace_gym.budget import Budget, BudgetExceeded
from cspace_gym.cspace import CSpace
from cspace_gym.hole_index import HoleIndex
from cspace_gym.integrate import integrate, integrate_scene
from cspace_gym.machined import plate_mesh
from cspace_gym.polytope import Polytope
from cspace_gym.scene import load_scene
from cspace_gym.spaces.occlusion import line_of_sight_clear, occlusion_holes


@pytest.fixture(scope="module")
def machined():
    return load_scene("machined")


def test_plate_is_realistic_and_deterministic(machined):
    m = plate_mesh()
    assert len(m.faces) >= 20_000 and m.is_watertight and m.is_volume
    again = plate_mesh()
    assert np.array_equal(m.vertices, again.vertices) and np.array_equal(m.faces, again.faces)
    body = machined.object_body
    assert body.info["decomposition"] == "triangles" and body.pieces == ()
    assert len(machined.features) >= 20 and len(machined.occluders) >= 5
    assert list(machined.sensor.device_names) == ["s1", "s2"]
    rng = machined.orientation.range
    assert np.allclose(rng.lo, -5) and np.allclose(rng.hi, 5)


def test_features_lie_on_the_plate_faces(machined):
    """Every planar feature's surface points are on the plate (within 1e-6 mm), pocket
    features have their floor points on the pocket floor, on several distinct faces."""
    body = machined.object_body
    normals = set()
    for f in machined.features:
        G = f.surface_points
        on = body.distance(G) <= 1e-6
        if f.kind == "planar":
            assert on.all(), f.name
        else:                                   # concave: the floor square is on the part
            assert on[len(G) // 2:].all() or on.sum() >= 4, f.name
        normals.add((tuple(np.round(f.normal, 6)), round(float(f.position[2]), 3)))
    assert len(normals) >= 8


@pytest.mark.parametrize("name, euler", [("p4_floor", [0, 25, 0]), ("p1_pocket", [0, 0, 25]),
                                         ("p2_floor", [30, 20, 10])])
def test_triangle_shadows_are_exact_against_ray_casting(machined, name, euler):
    """Positions of a wide single-orientation space: the triangle-shadow C6 keeps exactly the
    positions whose lines of sight (camera and projector) embree finds clear."""
    f = machined.feature(name)
    R = world_rotations(f.rotation, [euler])
    base = integrate(machined.sensor, [f], R, occlusion=None, volumes=False).space()
    holes = occlusion_holes(base, machined.sensor, [f], [machined.object_body])
    assert len(holes) > 100
    space = base.subtract(*holes)
    P = base.sample(3000, np.random.default_rng(0))
    clear = line_of_sight_clear(machined.sensor, [f], base.poses(P), [machined.object_body])
    assert 0.3 < clear.mean() < 0.999            # the pocket really occludes part of the space
    near = _near_a_hole_boundary(holes, P, base, 1e-6)   # grazing lines of sight: ray casting is ill-posed
    agree = space.contains(P) == clear
    assert agree[~near].all(), int((~agree[~near]).sum())


def _near_a_hole_boundary(holes, P, base, eps):
    V = base.convex.vertices
    index = HoleIndex(holes, V.min(axis=0) - 1, V.max(axis=0) + 1)
    i, j = index.pairs(P)
    slack = np.min(index.b[j] - np.einsum("krc,kc->kr", index.A[j], P[i]), axis=1)
    near = np.zeros(len(P), bool)
    near[i[np.abs(slack) < eps]] = True
    return near


def _random_holes(n, seed):
    rng = np.random.default_rng(seed)
    return [Polytope.from_points(c + rng.normal(size=(8, 3)) * 4.0) for c in rng.uniform(0, 100, (n, 3))]


def test_hole_index_equals_the_plain_loop():
    holes = _random_holes(200, 1) + [Polytope.box([-50, -50, 40], [200, 200, 45])]   # one big hole
    P = np.random.default_rng(2).uniform(-5, 105, (5_000, 3))
    idx = HoleIndex(holes, np.zeros(3), np.full(3, 100.0))
    loop = np.zeros(len(P), bool)
    for h in holes:
        loop |= h.contains(P)
    box = np.all((P >= 0) & (P <= 100), axis=1)      # the index only answers inside its box
    assert np.array_equal(idx.inside_any(P)[box], loop[box])
    assert np.array_equal(idx.inside_any(P, shrink=0.5)[box],
                          np.any([h.slack(P[box]) >= 0.5 for h in holes], axis=0))
    space = CSpace(Polytope.box([0, 0, 0], [100, 100, 100]), np.eye(3)[None], holes=holes)
    assert np.array_equal(space.contains(P), box & ~loop)


def _slanted_sheets(n, seed):
    """Thin wedges from random apexes through small far triangles: long slanted shadows
    that cross the whole box (the case a box index cannot separate)."""
    rng = np.random.default_rng(seed)
    out = []
    for apex in rng.uniform(-20, 120, (n, 3)):
        tri = rng.uniform(0, 100, 3) + rng.normal(size=(3, 3)) * 6.0
        far = apex + 3.0 * (tri - apex)
        out.append(Polytope.from_points(np.vstack([tri, far])))
    return out


def test_hole_index_on_long_slanted_sheets_equals_the_plain_loop():
    holes = _slanted_sheets(400, 4) + [Polytope.box([10, -50, -50], [12, 200, 200])]   # axis-aligned rows
    idx = HoleIndex(holes, np.zeros(3), np.full(3, 100.0))
    c0, c1 = (np.clip(np.floor(x / 100 * idx.shape), 0, idx.shape - 1) for x in (idx.mins, idx.maxs))
    assert idx.registrations < 0.5 * np.prod(c1 - c0 + 1, axis=1).sum()   # fewer cells than the boxes span
    P = np.random.default_rng(5).uniform(0, 100, (20_000, 3))
    P[:2000] = np.round(P[:2000] / 100 * idx.shape[0]) * 100 / idx.shape[0]         # on cell boundaries
    loop = np.zeros(len(P), bool)
    for h in holes:
        loop |= h.contains(P)
    assert 0.05 < loop.mean() < 0.95
    assert np.array_equal(idx.inside_any(P), loop)


def test_monte_carlo_volume_and_its_standard_error():
    holes = _random_holes(200, 3)
    conv = Polytope.box([0, 0, 0], [100, 100, 100])
    exact = CSpace(conv, np.eye(3)[None], holes=holes[:30]).volume_estimate()
    assert exact.method == "exact" and exact.se == 0
    few = CSpace(conv, np.eye(3)[None], holes=holes[:30], budget=Budget(exact_volume_max_holes=10))
    mc = few.volume_estimate()
    assert mc.method == "monte_carlo" and mc.samples == 200_000 and mc.se > 0
    assert abs(mc.value - exact.value) < 4 * mc.se
    assert few.volume_estimate() == mc                  # seeded: deterministic
    many = CSpace(conv, np.eye(3)[None], holes=holes, budget=Budget(mesh_max_holes=100))
    assert many.volume_estimate().method == "monte_carlo"
    with pytest.raises(BudgetExceeded, match="holes in a mesh Boolean"):
        many.to_trimesh()


def test_sampling_many_holes_and_the_candidate_budget():
    holes = _random_holes(2000, 4)
    space = CSpace(Polytope.box([0, 0, 0], [100, 100, 100]), np.eye(3)[None], holes=holes)
    P = space.sample(1000, np.random.default_rng(0))
    assert space.contains(P).all()
    hidden = CSpace(Polytope.box([0, 0, 0], [1, 1, 1]), np.eye(3)[None],
                    holes=[Polytope.box([-1, -1, -1], [0.999, 2, 2])] * 20)
    with pytest.raises(BudgetExceeded, match="candidates"):
        hidden.sample(1000, np.random.default_rng(0), max_tries=20_000)


def test_occlusion_budget_stops_before_building(machined):
    with pytest.raises(BudgetExceeded) as err:
        integrate_scene(machined, ["p4_floor"], volumes=False, budget=Budget(max_holes=5))
    e = err.value
    assert e.constraint == "C6 occlusion" and e.limit == 5 and e.count > 5
    assert "p4_floor" in str(e) and "object" in str(e)


def test_cli_sample_reports_the_budget(tmp_path, machined):
    from agents.cli import main

    out = tmp_path / "poses.json"
    assert main(["sample", "--scene", "machined", "--feature", "p4_floor", "--n", "5", "--json", str(out),
                 "--max-holes", "3"]) == 2
    assert not out.exists()
    assert main(["sample", "--scene", "machined", "--feature", "t3", "--n", "20", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["volume_method"] in ("exact", "monte_carlo") and data["volume_se_mm3"] >= 0
    assert len(data["poses"]) == 20 and data["volume_mm3"] > 0
