"""``cspace-gym plan``: the fewest viewpoints of a scene (:mod:`cspace_gym.planning`), with the
cell's analytic OPW IK (:mod:`envs.fanuc`) as the reachability test of every witness pose.

This module lives in ``envs`` because the IK does: the planner itself imports no robot solver
and takes the IK as a callable (:func:`cell_ik`). Output: the plan JSON (``--json``; keys are a contract: added, never renamed) and,
with ``--out``, ``plan.glb`` (the part, the occluders and one frustum per viewpoint and device
in the viewpoint's colour), ``plan.png`` and ``plan.txt`` (the plan table).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import fanuc

#: Home configuration of the tour (deg): the cell's initial configuration.
HOME_DEG = np.zeros(6)


def cell_ik(robot, home_deg=HOME_DEG):
    """``ik(poses) -> joints`` for :func:`cspace_gym.planning.plan_viewpoints`: the tool0 target
    ``base^-1 T mount^-1`` of each reference-device pose, solved by the batch OPW IK within the
    joint limits; per pose the branch of smallest largest-joint excursion from ``home_deg``
    (NaN row when no branch is valid). Collisions are not checked (no simulator here)."""
    if robot is None:
        raise ValueError("plan: the scene has no robot; reachability needs one (robot: section)")
    if robot.model != "fanuc_m20ia":
        raise ValueError(f"plan: analytic IK exists for fanuc_m20ia only, got robot model {robot.model!r}")
    base_inv, mount_inv = np.linalg.inv(robot.base), np.linalg.inv(robot.mount)
    home = np.asarray(home_deg, float)

    def ik(poses):
        T = base_inv @ np.asarray(poses, float).reshape(-1, 4, 4) @ mount_inv
        q, ok = fanuc.inverse_kinematics_batch(T, q_current_deg=home)
        cost = np.where(ok, np.max(np.abs(np.nan_to_num(q) - home), axis=-1), np.inf)
        k = np.argmin(cost, axis=1)
        out = q[np.arange(len(T)), k]
        out[~np.isfinite(cost[np.arange(len(T)), k])] = np.nan
        return out

    return ik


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
    plan, how = plan_scene(scene, args.features, orientations=args.orientations, ik=cell_ik(scene.robot),
                           home_deg=HOME_DEG, seed=args.seed, time_limit=args.time_limit, max_tests=args.max_tests,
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
