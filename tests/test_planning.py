"""Viewpoint planning, the combinatorial parts: the maximal feasible sets (cliques, Max-Miner,
closures) against brute force, minimum cover (HiGHS) against brute force, greedy, the tour (Held-Karp against brute force, the heuristic), the orientation grid and the
housing part."""
import itertools

import numpy as np
import pytest

from cspace_gym.parts import Boss, HousingSpec, Pocket, Rib, housing_body, housing_from_dict
from cspace_gym.planning import PlanningBudgetError, Witness, cone_eulers, greedy_cover, maximal_feasible_sets, min_cover, \
    plan_tour
from cspace_gym.planning.tour import _length, _nearest_neighbour, _two_opt, joint_distance
from cspace_gym.transforms import NULL_ORIENTATION, euler_zyx


def brute_force_cover(sets, features):
    for k in range(1, len(sets) + 1):
        for combo in itertools.combinations(range(len(sets)), k):
            if set(features) <= set().union(*[set(sets[j]) for j in combo]):
                return k
    return None


def random_instance(rng, K, n_sets):
    sets = []
    for _ in range(n_sets):
        size = int(rng.integers(1, max(2, K // 2) + 1))
        sets.append(tuple(sorted(rng.choice(K, size=size, replace=False).tolist())))
    return sets


class PointOracle:
    """A stand-in for FeasibilityOracle with the same structure: per rotation, feature i is
    acquirable from the positions in ``cover[r][i]`` (a finite set of integers); a subset is
    feasible when one position serves all of it, and that position is its witness. Pairwise
    feasibility does not imply feasibility here (three sets can meet pairwise only)."""

    def __init__(self, cover):
        self.cover = cover
        self.features = list(range(len(cover[0])))
        self.rotations = list(range(len(cover)))
        self.stats = {"tests": 0}

    def test(self, r, subset, hints=()):
        self.stats["tests"] += 1
        common = set.intersection(*[self.cover[r][i] for i in subset])
        return Witness(r, np.array([min(common), 0.0, 0.0]), 1.0, None) if common else None

    def closure(self, w, among):
        p = int(w.position[0])
        return tuple(i for i in among if p in self.cover[w.rotation][i]), 1.0


def brute_maximal(cover):
    out = set()
    for r, sets in enumerate(cover):
        feas = [frozenset(s) for k in range(1, len(sets) + 1) for s in itertools.combinations(range(len(sets)), k)
                if set.intersection(*[sets[i] for i in s])]
        out |= set(feas)
    return {s for s in out if not any(s < t for t in out)}


def test_maximal_sets_equal_brute_force_over_subsets():
    rng = np.random.default_rng(5)
    n_clique_runs = 0
    for trial in range(60):
        K, m, n_pos = int(rng.integers(3, 9)), int(rng.integers(1, 4)), int(rng.integers(2, 9))
        cover = [[set(rng.choice(n_pos, size=int(rng.integers(0, n_pos + 1)), replace=False).tolist())
                  for _ in range(K)] for _ in range(m)]
        if trial == 0:                   # a triangle that meets pairwise only, plus a shared feature
            cover = [[{0, 1}, {1, 2}, {2, 0}, {0, 1, 2}]]
        oracle = PointOracle(cover)
        sets, counts = maximal_feasible_sets(oracle)
        got = [frozenset(s.features) for s in sets]
        assert len(got) == len(set(got)) and set(got) == brute_maximal(cover), trial
        for s in sets:                                   # every witness serves its whole set
            assert all(int(s.witness.position[0]) in cover[s.rotation][i] for i in s.features)
        n_clique_runs += counts["cliques"] > 0
    assert n_clique_runs > 10                            # the pairwise-graph path ran
    with pytest.raises(PlanningBudgetError, match="max_cliques=1"):
        maximal_feasible_sets(PointOracle([[{0}, {1}, {0, 1}, {2}]]), max_cliques=1)   # cliques {0, 2}, {1, 2}, {3}


def test_min_cover_equals_brute_force_and_greedy_is_never_better():
    rng = np.random.default_rng(7)
    gaps = 0
    for _ in range(60):
        K = int(rng.integers(3, 7))
        sets = random_instance(rng, K, int(rng.integers(3, 10)))
        feats = sorted(set().union(*map(set, sets)))
        cover = min_cover(sets, feats)
        assert cover.status == "optimal"
        assert cover.count == brute_force_cover(sets, feats)
        assert set(feats) <= set().union(*[set(sets[j]) for j in cover.chosen])
        assert cover.lower_bound <= cover.count and cover.lp_value <= cover.count + 1e-9
        g = greedy_cover(sets, feats)
        assert set(feats) <= set().union(*[set(sets[j]) for j in g])
        assert len(g) >= cover.count
        gaps += len(g) > cover.count
    assert gaps > 0, "the instances should include some where greedy is worse than the optimum"


def test_min_cover_known_greedy_trap():
    # greedy takes the big middle set first and then needs both halves; the optimum is the halves
    sets = [(1, 2, 4, 5), (0, 1, 2), (3, 4, 5)]
    feats = list(range(6))
    assert min_cover(sets, feats).count == 2
    assert len(greedy_cover(sets, feats)) == 3


def test_min_cover_infeasible_and_bad_time_limit():
    assert min_cover([(0,)], [0, 1]).status == "infeasible"
    assert min_cover([], []).status == "infeasible"
    with pytest.raises(ValueError, match="time_limit"):
        min_cover([(0,)], [0], time_limit=0)


def test_held_karp_equals_brute_force_and_heuristic_is_not_better():
    rng = np.random.default_rng(3)
    for k in (1, 2, 4, 6, 7):
        q = rng.uniform(-90, 90, size=(k, 6))
        home = np.zeros(6)
        tour = plan_tour(q, home)
        assert tour.method == "held-karp" and sorted(tour.order) == list(range(k))
        nodes = np.vstack([home, q])
        D = joint_distance(nodes[:, None], nodes[None])
        best = min(_length(D, list(p)) for p in itertools.permutations(range(k)))
        assert tour.joint_travel_deg == pytest.approx(best)
        heur = _two_opt(D, _nearest_neighbour(D))
        assert _length(D, heur) >= best - 1e-9


def test_tour_heuristic_beyond_twelve_is_a_permutation():
    q = np.random.default_rng(0).uniform(-120, 120, size=(15, 6))
    tour = plan_tour(q, np.zeros(6))
    assert tour.method == "nearest-neighbour+2-opt" and sorted(tour.order) == list(range(15))
    nodes = np.vstack([np.zeros(6), q])
    D = joint_distance(nodes[:, None], nodes[None])
    assert tour.joint_travel_deg <= _length(D, _nearest_neighbour(D)) + 1e-9
    with pytest.raises(ValueError, match="finite"):
        plan_tour(np.full((2, 6), np.nan), np.zeros(6))


def test_cone_grid_stays_in_the_cone():
    e = cone_eulers(9, 30.0)
    assert e.shape == (9, 3) and np.allclose(e[0], 0)
    R = NULL_ORIENTATION @ euler_zyx(e)                     # feature frame = world
    tilt = np.degrees(np.arccos(np.clip(-R[:, 2, 2], -1, 1)))
    assert tilt.max() == pytest.approx(30.0, abs=1e-6) and tilt[0] == pytest.approx(0.0, abs=1e-9)
    assert len(np.unique(np.round(R[:, :, 2], 6), axis=0)) == 9
    with pytest.raises(ValueError, match="positive integer"):
        cone_eulers(0, 10.0)


def test_housing_cover_is_exact_and_validated():
    spec = HousingSpec((200, 120, 60), (Pocket(-80, -20, -40, 20, 30),), (Boss(40, 30, 15, 25),),
                       (Rib(0, 8, -50, 0, 20),))
    body = housing_body("h", spec)
    assert body.mesh.is_watertight and not body.convex
    assert body.info["pieces_volume"] == pytest.approx(body.info["mesh_volume"], rel=1e-6)
    expected = 200 * 120 * 60 - 60 * 60 * 30 + 4 * 15 ** 2 * np.sin(np.pi / 4) * 25 + 8 * 50 * 20
    assert body.info["mesh_volume"] == pytest.approx(expected, rel=1e-6)
    # a pocket floor point is on the body's surface, a point above the pocket is not inside
    assert body.carries(np.array([[-50, 0, -30.0]]), 0.01).all()
    assert not body.contains(np.array([[-50, 0, -10.0]])).any()
    with pytest.raises(ValueError, match="depth"):
        HousingSpec((200, 120, 60), (Pocket(-80, -20, -40, 20, 70),))
    with pytest.raises(ValueError, match="over pockets"):
        HousingSpec((200, 120, 60), (Pocket(-80, -20, -40, 20, 30),), (Boss(-50, 0, 10, 5),))
    with pytest.raises(ValueError, match=r"pockets\[0\]"):
        housing_from_dict({"block": [200, 120, 60], "pockets": [[1, 2, 3]]})


def test_bad_planning_arguments_fail_before_any_work():
    from cspace_gym.planning import plan_scene
    from cspace_gym.scene import load_scene

    scene = load_scene("inspection")
    for kw, msg in ((dict(time_limit=0), "time_limit"), (dict(max_tests=0), "max_tests"),
                    (dict(orientations=0), "positive integer")):
        with pytest.raises(ValueError, match=msg):
            plan_scene(scene, ["t1"], **kw)
    with pytest.raises(ValueError, match="unique"):
        plan_scene(scene, ["t1", "t1"])
