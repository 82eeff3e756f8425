"""Learning benchmark (not a test).

Trains PPO and/or SAC on ``CSpaceGym/ViewpointSearchRandom-v0`` (default 200 000 steps each),
then evaluates the learned policies with CEM, the oracle and the normal-offset heuristic on 200
held-out episodes (seeds ``agents.evaluate.TEST_SEED_BASE + k``) and prints the figures, the
learning curve (the periodic held-out evaluation of ``agents.train``) and the wall times.

    python bench/bench_learning.py --algos ppo --steps 200000 --out runs/learning
    python bench/bench_learning.py --algos ppo --steps 20000 --eval-every 2000    # short version

Success of a learned policy is reported within its training horizon (20 steps, the env's
``horizon``) and in one step; the search agents within 100 evaluations.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

ENV = "CSpaceGym/ViewpointSearchRandom-v0"


def main(argv=None) -> int:
    from agents.evaluate import evaluate, plot, table, write_json
    from agents.train import TrainConfig, train

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algos", default="ppo,sac")
    ap.add_argument("--env", default=ENV)
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--eval-every", type=int, default=10_000)
    ap.add_argument("--eval-episodes", type=int, default=50)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--horizon", type=int, default=20, help="training episode length (1: one-shot placement)")
    ap.add_argument("--gamma", type=float, default=0.99,
                    help="discount; 0 for --horizon 1 (a one-shot placement is a contextual bandit: "
                         "bootstrapping on the truncated step would value tries the episode never has)")
    ap.add_argument("--search", default="cem,oracle,normal-offset,oracle-center",
                    help="search agents evaluated after training (empty: none)")
    ap.add_argument("--vec", default="dummy")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget", type=int, default=100)
    ap.add_argument("--out", default="runs/learning")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)

    summary = {"env": args.env, "steps": args.steps, "runs": {}}
    models = []
    for algo in [a.strip() for a in args.algos.split(",") if a.strip()]:
        out = os.path.join(args.out, algo)
        cfg = TrainConfig(algo, args.env, args.steps, out, seed=args.seed, n_envs=args.n_envs, vec=args.vec,
                          eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                          checkpoint_every=args.eval_every, horizon=args.horizon, gamma=args.gamma)
        t = time.perf_counter()
        conf = train(cfg, resume=args.resume, progress=not args.no_progress)
        wall = time.perf_counter() - t
        with open(os.path.join(out, "eval.csv")) as fh:
            curve = list(csv.DictReader(fh))
        print(f"\n{algo}: {conf['timesteps']} steps, training wall time {conf['wall_s']:.0f} s (this call {wall:.0f} s)")
        print(f"learning curve (held-out validation seeds, deterministic policy, {args.horizon}-step episodes):")
        print("  steps     success  [95% CI]          one-step  return")
        for r in curve:
            print(f"  {int(r['timesteps']):>7}   {float(r['success_rate']):.3f}   [{float(r['success_ci95_lo']):.3f}, "
                  f"{float(r['success_ci95_hi']):.3f}]    {float(r['one_step_success_rate']):.3f}     "
                  f"{float(r['return_mean']):+.3f}")
        summary["runs"][algo] = {"timesteps": conf["timesteps"], "wall_s": conf["wall_s"], "curve": curve,
                                 "final_eval": conf["final_eval"]}
        models.append(f"{algo}:{out}")

    t = time.perf_counter()
    policies = evaluate(args.env, models, args.episodes, seed=args.seed, budget=20, margins=True,
                        progress=not args.no_progress) if models else None
    names = [a.strip() for a in args.search.split(",") if a.strip()]
    search = evaluate(args.env, names, args.episodes, seed=args.seed, budget=args.budget, margins=True,
                      progress=not args.no_progress) if names else {"env": args.env, "agents": {}}
    print()
    if policies:
        print(table(policies))
        print()
    if search["agents"]:
        print(table(search))
    print(f"evaluation wall time {time.perf_counter() - t:.0f} s")
    os.makedirs(args.out, exist_ok=True)
    summary["policies"], summary["search"] = policies, search
    write_json(summary, os.path.join(args.out, "bench_learning.json"))
    merged = dict(search if search["agents"] else policies)
    merged["agents"] = {**(policies["agents"] if policies else {}), **search["agents"]}
    merged["budget"] = max(args.budget, 20)
    plot(merged, os.path.join(args.out, "bench_learning.png"))
    print(f"wrote {os.path.join(args.out, 'bench_learning.json')} and bench_learning.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
