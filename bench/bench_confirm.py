"""Agreement of the env's two confirm modes (``confirm="analytic"`` vs ``"render"``).

For every sparse env id, ``--n`` poses in one-step episodes (seeds ``--seed`` ...): half the
oracle's action (``env.unwrapped.sample_valid_action``), half uniform random actions. Each pose
is evaluated once with rendering; its analytic-mode success is read from the same outcome
(in the C-space and placed collision-free: exactly what ``confirm="analytic"`` rewards).

* precision: of the poses the analytic mode calls a success, the share rendering confirms;
* recall: of the poses rendering confirms, the share the analytic mode calls a success. It is 1
  by construction (render success = analytic success AND rendering), printed as a check.

Run: ``python bench/bench_confirm.py [--n 1000] [--seed 0] [--ids ID,...]``.
"""
from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import envs  # noqa: F401  (registers the ids)
from envs import SEARCH_IDS as ENV_IDS


def agreement(env_id: str, n: int, seed: int) -> dict:
    env = gym.make(env_id, horizon=1)
    u = env.unwrapped
    rng = np.random.default_rng(seed)
    analytic = rendered = both = 0
    t0 = time.perf_counter()
    for i in range(n):
        env.reset(seed=seed + i)
        a = u.sample_valid_action(rng) if i % 2 == 0 else None
        if a is None:
            a = rng.uniform(-1.0, 1.0, 6)
        _, _, _, _, info = env.step(a)
        ok_a = bool(info["in_cspace"] and info["collision_free"] is True)
        ok_r = bool(info["success"])
        analytic += ok_a
        rendered += ok_r
        both += ok_a and ok_r
    env.close()
    return {"id": env_id, "n": n, "seed": seed, "analytic_success": analytic, "render_success": rendered,
            "precision": both / analytic if analytic else None, "recall": both / rendered if rendered else None,
            "seconds": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ids", default=",".join(i for i in ENV_IDS if "Dense" not in i))
    args = ap.parse_args()
    if args.n < 2:
        raise SystemExit("--n must be >= 2 (half oracle, half random poses)")
    for env_id in args.ids.split(","):
        r = agreement(env_id, args.n, args.seed)
        fmt = lambda x: "-" if x is None else f"{x:.4f}"  # noqa: E731
        print(f"{env_id}: precision {fmt(r['precision'])} ({r['render_success']}/{r['analytic_success']}), "
              f"recall {fmt(r['recall'])}, n {r['n']}, {r['seconds']:.0f} s")
        print(json.dumps(r))


if __name__ == "__main__":
    main()
