"""Learning curve of training runs (not a test): the periodic validation evaluation that
``cspace-gym train`` writes to ``OUT/eval.csv``, one-step success against wall-clock minutes.

    python bench/learning_curve.py runs/sac_medium --png docs/learning/sac_medium_curve.png \
        --target 0.9 --test docs/learning/sac_medium_eval_medium.json

``--test`` adds the held-out test split's one-step success of each policy named in that
``cspace-gym evaluate`` JSON (with its 95 % interval) at the run's final wall time.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def read_curve(run: str) -> dict:
    """``{"minutes": [...], "steps": [...], "one_step": [...], "success": [...]}`` of ``run/eval.csv``."""
    path = os.path.join(run, "eval.csv")
    if not os.path.exists(path):
        raise SystemExit(f"learning_curve: {path} not found (is {run!r} a `cspace-gym train` output directory?)")
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {"minutes": [float(r["wall_s"]) / 60 for r in rows], "steps": [int(r["timesteps"]) for r in rows],
            "one_step": [float(r["one_step_success_rate"]) for r in rows],
            "success": [float(r["success_rate"]) for r in rows]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="training output directories (each with eval.csv)")
    ap.add_argument("--png", required=True)
    ap.add_argument("--target", type=float, default=None, help="draw a horizontal target line")
    ap.add_argument("--test", default=None, help="`cspace-gym evaluate` JSON of the trained policies")
    args = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import io

    from agents.train import atomic_write_bytes

    fig, ax = plt.subplots(figsize=(7, 4.5))
    end = 0.0
    for run in args.runs:
        c = read_curve(run)
        ax.plot(c["minutes"], c["one_step"], marker="o", label=f"{os.path.basename(os.path.normpath(run))} "
                                                                 f"(validation, {c['steps'][-1]} steps)")
        end = max(end, c["minutes"][-1] if c["minutes"] else 0.0)
    if args.test:
        with open(args.test) as fh:
            res = json.load(fh)
        for name, a in res["agents"].items():
            lo, hi = a["one_step_ci95"]
            p = a["one_step_success_rate"]
            ax.errorbar([end], [p], yerr=[[p - lo], [hi - p]], fmt="s", capsize=4,
                        label=f"{name}: {res['split']} split, {a['episodes']} episodes")
    if args.target is not None:
        ax.axhline(args.target, color="grey", ls="--", lw=1, label=f"target {args.target}")
    ax.set_xlabel("wall-clock minutes of training")
    ax.set_ylabel("one-step success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=120, format="png")
    os.makedirs(os.path.dirname(os.path.abspath(args.png)), exist_ok=True)
    atomic_write_bytes(args.png, buf.getvalue())
    plt.close(fig)
    print(args.png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
