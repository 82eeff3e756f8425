"""``cspace-gym plan``: the fewest viewpoints of a scene (:mod:`cspace_gym.planning`), with the
cell's analytic OPW IK (:mod:`envs.fanuc`) and its collision test (:class:`envs.cell.Cell`) as
the reachability test of every witness pose.

This module lives in ``envs`` because the IK and the simulated cell do: the planner itself
imports no robot solver and no simulator and takes reachability as a callable
(:class:`CollisionFreeIK`; :func:`cell_ik` is the kinematic-only one). Output: the plan JSON (``--json``; keys are a contract: added, never renamed) and,
with ``--out``, ``plan.glb`` (the part, the occluders and one frustum per viewpoint and device
in the viewpoint's colour), ``plan.png`` and ``plan.txt`` (the plan table).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from . import fanuc

#: Home configuration of the tour (deg): the cell's initial configuration.
HOME_DEG = np.zeros(6)


def _check_robot(robot) -> None:
    if robot is None:
        raise ValueError("plan: the scene has no robot; reachability needs one (robot: section)")
    if robot.model != "fanuc_m20ia":
        raise ValueError(f"plan: analytic IK exists for fanuc_m20ia only, got robot model {robot.model!r}")


def _branches(robot, poses, home):
    """Batch OPW IK of reference-device ``poses`` (n, 4, 4): the (n, b, 6) branches (deg), their
    validity (n, b) and per pose the branch order by largest-joint excursion from ``home``."""
    T = np.linalg.inv(robot.base) @ np.asarray(poses, float).reshape(-1, 4, 4) @ np.linalg.inv(robot.mount)
    q, ok = fanuc.inverse_kinematics_batch(T, q_current_deg=home)
    cost = np.where(ok, np.max(np.abs(np.nan_to_num(q) - home), axis=-1), np.inf)
    return q, ok, np.argsort(cost, axis=1, kind="stable")


def cell_ik(robot, home_deg=HOME_DEG):
    """Kinematic-only ``ik(poses) -> joints``: the tool0 target ``base^-1 T mount^-1`` of each
    reference-device pose, solved by the batch OPW IK within the joint limits; per pose the
    branch of smallest largest-joint excursion from ``home_deg`` (NaN row when no branch is
    valid). Collisions are NOT checked: the plan command uses :class:`CollisionFreeIK`."""
    _check_robot(robot)
    home = np.asarray(home_deg, float)

    def ik(poses):
        q, ok, order = _branches(robot, poses, home)
        k = order[:, 0]
        out = q[np.arange(len(q)), k]
        out[~ok[np.arange(len(q)), k]] = np.nan
        return out

    return ik


class CollisionFreeIK:
    """``ik(poses) -> joints`` for :func:`cspace_gym.planning.plan_viewpoints` that models the
    robot in its cell: per reference-device pose, the IK branches within the joint limits
    (:func:`cell_ik`'s batch OPW IK) in order of largest-joint excursion from ``home_deg``, and
    the first one at which the robot is free of self-collision and of every cell body (part,
    occluders, feature patches, floor; the sensor housings too), placed and tested by
    :meth:`envs.cell.Cell.place_first_collision_free`, the rule the env's step applies. NaN row:
    no valid branch is collision-free.

    ``cell``: a :class:`envs.cell.Cell` of ``scene`` to use (its placement is restored after
    each call); default: one is built and owned (:meth:`close`; left where the last test put it). ``poses`` and ``seconds``
    count the poses tested and the time spent."""

    def __init__(self, scene, home_deg=HOME_DEG, cell=None):
        from .cell import Cell

        _check_robot(scene.robot)
        self.robot, self.home = scene.robot, np.asarray(home_deg, float).reshape(6)
        self._own = cell is None
        self.cell = Cell(scene) if cell is None else cell
        self.poses, self.seconds = 0, 0.0

    def __call__(self, poses) -> np.ndarray:
        t = time.perf_counter()
        q, ok, order = _branches(self.robot, poses, self.home)
        out = np.full((len(q), 6), np.nan)
        q0 = self.cell.q.copy()
        try:
            for i in range(len(q)):
                sols = q[i, [k for k in order[i] if ok[i, k]]]
                if len(sols):
                    got = self.cell.place_first_collision_free(sols)
                    if got is not None:
                        out[i] = got
        finally:
            if not self._own:           # a borrowed cell gets its placement back
                self.cell.place(q0)
        self.poses += len(q)
        self.seconds += time.perf_counter() - t
        return out

    def close(self) -> None:
        """Close the cell if this object built it; idempotent."""
        if self._own:
            self._own = False
            self.cell.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def add_plan(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="fewest viewpoints acquiring every feature (exact for the orientation set O)")
    p.add_argument("--scene", required=True, help="built-in scene name or YAML file")
    p.add_argument("--features", nargs="+", default=None, metavar="NAME", help="features to plan (default: all)")
    p.add_argument("--orientations", type=int, default=None, metavar="N",
                   help="orientations per face of the incidence-cone grid (one-orientation scenes; default 7)")
    p.add_argument("--time-limit", type=float, default=60.0, metavar="S", help="MILP time limit in seconds")
    p.add_argument("--max-tests", type=int, default=20_000, help="budget of joint-space tests")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", required=True, metavar="OUT", help="output JSON file")
    p.add_argument("--out", default=None, metavar="DIR", help="also write plan.glb, plan.png, plan.txt")
    p.set_defaults(func=run_plan_command)


class _Bar:
    """A one-line progress bar on stderr over the orientations of O (and the tests so far)."""

    def __call__(self, done: int, total: int, tests: int) -> None:
        w = 30
        fill = int(w * done / max(total, 1))
        end = "\n" if done == total else ""
        print(f"\r[plan] orientations [{'#' * fill}{'.' * (w - fill)}] {done}/{total}, subsets tested {tests}",
              end=end, file=sys.stderr, flush=True)


def run_plan_command(args: argparse.Namespace) -> int:
    from cspace_gym.planning import plan_scene
    from cspace_gym.scene import load_scene

    if args.orientations is not None and args.orientations < 1:
        raise ValueError(f"--orientations must be >= 1, got {args.orientations}")
    if args.max_tests < 1:
        raise ValueError(f"--max-tests must be >= 1, got {args.max_tests}")
    scene = load_scene(args.scene)
    if args.features:
        missing = [n for n in args.features if n not in [f.name for f in scene.features]]
        if missing:
            raise ValueError(f"scene {scene.name}: no feature(s) {missing}; features {[f.name for f in scene.features]}")
    with CollisionFreeIK(scene, HOME_DEG) as ik:
        plan, how = plan_scene(scene, args.features, orientations=args.orientations, ik=ik, home_deg=HOME_DEG,
                               seed=args.seed, time_limit=args.time_limit, max_tests=args.max_tests,
                               progress=_Bar())
    out = plan.to_dict(scene.name, how)
    text = plan.table()
    if args.out:
        from cspace_gym.planning.picture import write_plan_outputs

        base, mount = np.asarray(scene.robot.base, float), np.asarray(scene.robot.mount, float)
        home = (base @ fanuc.forward_kinematics(np.asarray(HOME_DEG, float)) @ mount)[:3, 3]
        write_plan_outputs(Path(args.out), scene, plan, text, home_position=home)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1))
    print(text)
    print(f"wrote {args.json}" + (f" and plan.html, plan.glb, plan.png, plan.txt to {args.out}" if args.out else "")
          + f" ({plan.seconds:.2f} s)")
    return 0
