"""Planning env figures: bank build (time per task, rejected draws, optimum distribution), env
step time and ``evaluate`` of greedy-cspace and random-search on a split, with the reference
workload of bench/timing.py timed in the same run (the machine may be shared: quote ratios).

    python bench/bench_planning_env.py --n 40 --episodes 10 --json bench_planning_env.json
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from timing import median_time, reference_workload


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=40, help="tasks in the bank")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--split", default="test")
    ap.add_argument("--bank", default="planning_bank.npz")
    ap.add_argument("--json", default="bench_planning_env.json")
    args = ap.parse_args()
    from agents.planning import evaluate_planning, planning_table
    from envs.planning_tasks import build_planning_bank

    ref = median_time(reference_workload, 3)
    t = time.perf_counter()
    bank = build_planning_bank(args.n, seed=0, progress=True, time_budget_s=3600)
    build_s = time.perf_counter() - t
    bank.save(args.bank)
    a = bank.arrays
    out = {"load_average": os.getloadavg(), "reference_s": ref, "tasks": args.n, "build_s": build_s,
           "build_s_per_task": build_s / args.n, "build_x_reference_per_task": build_s / args.n / ref,
           "rejected_draws": int(a["attempt"].sum()),
           "tasks_redrawn": int((a["attempt"] > 0).sum()),
           "optimal_viewpoints": {str(k): int((a["optimal_viewpoints"] == k).sum())
                                  for k in np.unique(a["optimal_viewpoints"])},
           "greedy_above_optimum": int((a["greedy_count"] > a["optimal_viewpoints"]).sum()),
           "k_mean": float(a["n_features"].mean()),
           "splits": {s: int(len(bank.indices(s))) for s in ("train", "validation", "test")}}
    t = time.perf_counter()
    res = evaluate_planning("CSpaceGym/ViewpointPlanning-v0", ["greedy-cspace", "random-search"], args.episodes,
                            split=args.split, tasks=args.bank, progress=False)
    out["evaluate_s"] = time.perf_counter() - t
    out["evaluate"] = res
    out["reference_s_after"] = median_time(reference_workload, 3)
    print(json.dumps({k: v for k, v in out.items() if k != "evaluate"}, indent=1))
    print(planning_table(res))
    with open(args.json, "w") as fh:
        json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
