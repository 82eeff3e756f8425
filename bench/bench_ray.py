"""Training step rates: RLlib PPO with 1 and 2 env runners beside the stable-baselines3 PPO path, in
the same run (the figures of README "Running on a Ray cluster").

    python bench/bench_ray.py [--env ID] [--n-steps 64] [--iterations 3] [--confirm render]

Each configuration trains ``--iterations`` PPO iterations of ``--n-steps`` env steps per env; the
rate is env steps over the wall time of the iterations after the first (the first one includes the
env runners' warm-up). Setup (Ray start, env runner start) is reported separately. The reference
numpy workload (``timing.reference_workload``) is timed in the same run.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

from timing import median_time, reference_workload, write_json


def rllib_rate(env_id: str, runners: int, n_steps: int, iterations: int, confirm: str) -> dict:
    from agents.rllib_backend import build_config
    from agents.train import TrainConfig

    cfg = TrainConfig(algo="ppo", env=env_id, steps=10 ** 9, out="-", backend="rllib", env_runners=runners,
                      n_steps=n_steps, batch_size=min(64, n_steps), n_epochs=4, confirm=confirm)
    cfg.validate()
    t = time.perf_counter()
    algo = build_config(cfg, seed=0).build_algo()
    setup = time.perf_counter() - t
    try:
        times, steps = [], []
        for _ in range(iterations):
            t = time.perf_counter()
            res = algo.train()
            times.append(time.perf_counter() - t)
            steps.append(int(res["env_runners"]["num_env_steps_sampled"]))
    finally:
        algo.stop()
    rate = sum(steps[1:]) / sum(times[1:])
    return {"backend": "rllib", "env_runners": runners, "setup_s": setup, "iteration_s": times, "steps": steps,
            "steps_per_s": rate, "steps_per_s_per_runner": rate / max(runners, 1)}


def sb3_rate(env_id: str, n_steps: int, iterations: int, confirm: str) -> dict:
    from agents.train import TrainConfig, build_model, make_vec

    cfg = TrainConfig(algo="ppo", env=env_id, steps=10 ** 9, out="-", n_envs=1, vec="dummy", n_steps=n_steps,
                      batch_size=min(64, n_steps), n_epochs=4, confirm=confirm)
    venv = make_vec(cfg, 0)
    model = build_model(cfg, venv)
    try:
        model.learn(total_timesteps=n_steps)            # warm-up iteration
        t = time.perf_counter()
        model.learn(total_timesteps=n_steps * (iterations - 1), reset_num_timesteps=False)
        wall = time.perf_counter() - t
    finally:
        venv.close()
    return {"backend": "sb3", "n_envs": 1, "steps_per_s": n_steps * (iterations - 1) / wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="CSpaceGym/ViewpointSearchMedium-v0")
    ap.add_argument("--n-steps", type=int, default=64)
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--confirm", default="render", choices=("render", "analytic"))
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    if a.iterations < 2:
        ap.error("--iterations must be >= 2 (the first one is warm-up)")
    import ray

    import envs  # noqa: F401
    from agents.base import limit_blas_threads

    limit_blas_threads(1)
    ref = median_time(reference_workload, 5)
    rows = [sb3_rate(a.env, a.n_steps, a.iterations, a.confirm)]
    t = time.perf_counter()
    ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    ray_init = time.perf_counter() - t
    for runners in (1, 2):
        rows.append(rllib_rate(a.env, runners, a.n_steps, a.iterations, a.confirm))
    ray.shutdown()
    ref2 = median_time(reference_workload, 5)
    out = {"env": a.env, "confirm": a.confirm, "n_steps": a.n_steps, "reference_s": [ref, ref2],
           "ray_init_s": ray_init, "cpus": os.cpu_count(), "rows": rows}
    for r in rows:
        print(f"{r['backend']:5s} runners={r.get('env_runners', '-')}: {r['steps_per_s']:.1f} steps/s "
              f"({r['steps_per_s'] / rows[0]['steps_per_s']:.2f} x sb3)")
    print(f"reference workload {ref * 1e3:.0f} / {ref2 * 1e3:.0f} ms (before / after); ray.init {ray_init:.1f} s")
    write_json(a.json, out)


if __name__ == "__main__":
    main()
