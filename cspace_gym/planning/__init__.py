"""Viewpoint planning with C-spaces: the fewest viewpoints that acquire every feature, exact
for the orientation set O (maximal feasible subsets per orientation, minimum set cover by
HiGHS with its LP bound, greedy and one-per-feature baselines, a joint-space tour).
See ``docs/planning.md``."""
from .cover import Cover, greedy_cover, min_cover
from .enumerate import maximal_feasible_sets
from .feasible import FeasibilityOracle, FeasibleSet, PlanningBudgetError, Witness
from .orientations import cone_eulers, incidence_cone_grid, orientation_set
from .plan import Plan, Viewpoint, plan_scene, plan_viewpoints
from .tour import Tour, joint_distance, plan_tour

__all__ = ["Cover", "FeasibilityOracle", "FeasibleSet", "Plan", "PlanningBudgetError", "Tour", "Viewpoint",
           "Witness", "cone_eulers", "greedy_cover", "incidence_cone_grid", "joint_distance",
           "maximal_feasible_sets", "min_cover", "orientation_set", "plan_scene", "plan_tour", "plan_viewpoints"]
