"""``cspace-gym train``: PPO or SAC (stable-baselines3, ``MultiInputPolicy``) on a viewpoint env.

Vectorised envs
    ``--n-envs K`` copies (default 2: this machine has 2 cores) in a ``SubprocVecEnv`` (one
    process per env, ``forkserver``; each builds its own pybullet cell) when K > 1, else a
    ``DummyVecEnv`` (in process); ``--vec dummy`` forces the in-process one. Each copy is wrapped
    in ``Monitor`` (episode return and length for the logs).

Seeds (held-out evaluation, see :mod:`agents.evaluate`)
    Training env i is first reset with seed ``1000 * S + 100 * r + i`` (S = ``--seed`` < 1000,
    r = how many times the run was resumed, i < ``--n-envs`` <= 100); later episodes continue
    that env's generator. All training seeds are below ``VALIDATION_SEED_BASE`` (10^6). The
    periodic evaluation uses the fixed seeds ``VALIDATION_SEED_BASE + k``, k < ``--eval-episodes``;
    ``cspace-gym evaluate`` uses ``TEST_SEED_BASE + k`` (2 * 10^6 + k): three disjoint ranges.
    torch and the algorithm are seeded with S.

Periodic evaluation
    Every ``--eval-every`` steps the deterministic policy plays ``--eval-episodes`` episodes of a
    separate env (``--horizon`` steps per episode, default 20); success rate (Wilson 95 % interval),
    one-step success rate, mean return and length go to ``eval.csv`` (and the algorithm's logger).

Output directory
    ``progress.csv`` (stable-baselines3's CSV logger; TensorBoard event files under ``tb/`` when
    the ``tensorboard`` package is installed), ``eval.csv``, ``checkpoints/last.zip`` (+
    ``last_replay_buffer.pkl`` for SAC) and ``checkpoints/state.json``, every file written to a
    temporary name and then ``os.replace``-d (atomic on POSIX), ``final_model.zip`` and
    ``config.json`` (every argument, the seeds, versions, wall time and the last evaluation).
    ``--resume`` loads ``checkpoints/last.zip`` and trains up to ``--steps`` in total.
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import os
import platform
import time
from dataclasses import asdict, dataclass

import numpy as np

from .evaluate import TEST_SEED_BASE, VALIDATION_SEED_BASE, wilson

ALGOS = ("ppo", "sac")


@dataclass
class TrainConfig:
    """Every setting of a training run (saved as ``config.json``)."""

    algo: str
    env: str
    steps: int
    out: str
    seed: int = 0
    n_envs: int = 2
    vec: str = "auto"                 # auto | subproc | dummy
    eval_every: int = 10_000
    eval_episodes: int = 50
    checkpoint_every: int = 10_000
    learning_rate: float = 3e-4
    gamma: float = 0.99
    batch_size: int = 64              # PPO minibatch / SAC batch
    n_steps: int = 256                # PPO rollout length per env
    n_epochs: int = 10                # PPO epochs per rollout
    ent_coef: float = 0.0             # PPO entropy bonus
    buffer_size: int = 200_000        # SAC replay buffer (capped at --steps)
    learning_starts: int = 1_000      # SAC
    net_arch: tuple = (256, 256)
    device: str = "cpu"
    torch_threads: int = 1            # torch intra-op threads (see module doc)
    horizon: int = 20                 # env steps per episode (training and periodic evaluation)

    def validate(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"--algo must be one of {ALGOS}, got {self.algo!r}")
        if self.steps < 1 or self.n_envs < 1 or self.n_envs > 100:
            raise ValueError("--steps >= 1 and 1 <= --n-envs <= 100 required")
        if not 0 <= self.seed < 1000:
            raise ValueError("--seed must be in [0, 1000) (training seeds stay below the held-out ranges)")
        if self.vec not in ("auto", "subproc", "dummy"):
            raise ValueError("--vec must be auto, subproc or dummy")
        if self.horizon < 1:
            raise ValueError(f"--horizon must be >= 1 (env steps per episode), got {self.horizon}")
        if self.eval_every < 1 or self.eval_episodes < 1 or self.checkpoint_every < 1:
            raise ValueError("--eval-every, --eval-episodes and --checkpoint-every must be >= 1")


# ---------------------------------------------------------------------------- envs
def _make_env(env_id: str, horizon: int, split: str = "train"):
    """Module-level factory (picklable for subprocess workers). ``split``: the task-bank split
    the env draws from (``envs.task_bank``; ignored by ids without a bank)."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    import envs  # noqa: F401  (registers the ids in the worker)

    return Monitor(gym.make(env_id, horizon=horizon, split=split))


def make_vec(cfg: TrainConfig, resume_count: int):
    from functools import partial

    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [partial(_make_env, cfg.env, cfg.horizon) for _ in range(cfg.n_envs)]
    use_sub = cfg.vec == "subproc" or (cfg.vec == "auto" and cfg.n_envs > 1)
    venv = SubprocVecEnv(fns, start_method="forkserver") if use_sub else DummyVecEnv(fns)
    base = train_seed(cfg.seed, resume_count)
    venv.seed(base)                      # env i: base + i at its next reset
    return venv


def train_seed(seed: int, resume_count: int) -> int:
    base = 1000 * seed + 100 * min(resume_count, 9)
    assert base + 100 <= VALIDATION_SEED_BASE
    return base


# ---------------------------------------------------------------------------- evaluation
def evaluate_policy(model, env, episodes: int, seed_base: int = VALIDATION_SEED_BASE) -> dict:
    """Deterministic policy on ``episodes`` fixed seeds of ``env`` (its own horizon)."""
    succ = one = 0
    rets, lens = [], []
    for k in range(episodes):
        obs, info = env.reset(seed=seed_base + k)
        ret, n, done = 0.0, 0, False
        while not done:
            a, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, info = env.step(a)
            ret += float(r)
            n += 1
            done = term or trunc
            if info.get("success"):
                succ += 1
                one += n == 1
        rets.append(ret)
        lens.append(n)
    lo, hi = wilson(succ, episodes)
    return {"success_rate": succ / episodes, "success_ci95_lo": lo, "success_ci95_hi": hi,
            "one_step_success_rate": one / episodes, "return_mean": float(np.mean(rets)),
            "length_mean": float(np.mean(lens)), "episodes": episodes}


# ---------------------------------------------------------------------------- atomic files
def atomic_write_bytes(path: str, data: bytes) -> None:
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    tmp = os.path.join(d, f".{os.path.basename(path)}.tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_write_json(path: str, obj) -> None:
    atomic_write_bytes(path, json.dumps(obj, indent=2, default=str).encode())


def save_model_atomic(model, path: str) -> None:
    buf = io.BytesIO()
    model.save(buf)
    atomic_write_bytes(path, buf.getvalue())


# ---------------------------------------------------------------------------- callback
def _callback(cfg: TrainConfig, out: str, eval_env, state: dict, progress: bool):
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm.auto import tqdm

    class TrainCallback(BaseCallback):
        """Progress bar, periodic evaluation (eval.csv) and atomic checkpoints."""

        def _on_training_start(self):
            self.bar = tqdm(total=cfg.steps, initial=self.num_timesteps, desc=f"train {cfg.algo} {cfg.env}",
                            unit="step", disable=not progress)
            self.next_eval = (self.num_timesteps // cfg.eval_every + 1) * cfg.eval_every
            self.next_ckpt = (self.num_timesteps // cfg.checkpoint_every + 1) * cfg.checkpoint_every
            self.last_n = self.num_timesteps

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.last_n)
            self.last_n = self.num_timesteps
            if self.num_timesteps >= self.next_eval:
                self.next_eval += cfg.eval_every
                self.evaluate()
            if self.num_timesteps >= self.next_ckpt:
                self.next_ckpt += cfg.checkpoint_every
                checkpoint(self.model, cfg, out, state)
            return True

        def evaluate(self):
            t = time.perf_counter()
            res = evaluate_policy(self.model, eval_env, cfg.eval_episodes)
            row = {"timesteps": self.num_timesteps, "wall_s": state["wall_s"] + time.perf_counter() - state["t0"],
                   **res, "eval_s": time.perf_counter() - t}
            state["evals"].append(row)
            path = os.path.join(out, "eval.csv")
            new = not os.path.exists(path)
            with open(path, "a", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(row))
                if new:
                    w.writeheader()
                w.writerow(row)
            for k in ("success_rate", "one_step_success_rate", "return_mean"):
                self.logger.record(f"eval/{k}", res[k])
            self.bar.set_postfix(success=f"{res['success_rate']:.2f}", one_step=f"{res['one_step_success_rate']:.2f}")

        def _on_training_end(self):
            self.bar.close()

    return TrainCallback()


def checkpoint(model, cfg: TrainConfig, out: str, state: dict) -> None:
    ck = os.path.join(out, "checkpoints")
    save_model_atomic(model, os.path.join(ck, "last.zip"))
    if cfg.algo == "sac":
        import pickle

        atomic_write_bytes(os.path.join(ck, "last_replay_buffer.pkl"), pickle.dumps(model.replay_buffer))
    st = {k: v for k, v in state.items() if k != "t0"}
    st["timesteps"] = int(model.num_timesteps)
    st["wall_s"] = state["wall_s"] + time.perf_counter() - state["t0"]
    atomic_write_json(os.path.join(ck, "state.json"), st)


# ---------------------------------------------------------------------------- train
def build_model(cfg: TrainConfig, venv, out: str):
    import stable_baselines3 as sb3

    policy_kwargs = {"net_arch": list(cfg.net_arch)}
    if cfg.algo == "ppo":
        return sb3.PPO("MultiInputPolicy", venv, learning_rate=cfg.learning_rate, n_steps=cfg.n_steps,
                       batch_size=cfg.batch_size, n_epochs=cfg.n_epochs, gamma=cfg.gamma, ent_coef=cfg.ent_coef,
                       policy_kwargs=policy_kwargs, seed=cfg.seed, device=cfg.device, verbose=0)
    return sb3.SAC("MultiInputPolicy", venv, learning_rate=cfg.learning_rate,
                   buffer_size=min(cfg.buffer_size, max(cfg.steps, 1000)), learning_starts=cfg.learning_starts,
                   batch_size=max(cfg.batch_size, 64), gamma=cfg.gamma, policy_kwargs=policy_kwargs, seed=cfg.seed,
                   device=cfg.device, verbose=0)


def train(cfg: TrainConfig, resume: bool = False, progress: bool = True) -> dict:
    """Train, evaluate periodically, checkpoint; returns the saved config dict."""
    import gymnasium as gym
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.logger import configure

    import envs  # noqa: F401

    from .base import limit_blas_threads

    cfg.validate()
    limit_blas_threads(1)          # before the workers start: they inherit the variables
    torch.set_num_threads(max(1, cfg.torch_threads))
    if cfg.env not in gym.registry:
        raise ValueError(f"unknown env id {cfg.env!r}")
    out = os.path.abspath(cfg.out)
    os.makedirs(out, exist_ok=True)
    ck = os.path.join(out, "checkpoints")
    state = {"evals": [], "wall_s": 0.0, "resume_count": 0, "timesteps": 0}
    last = os.path.join(ck, "last.zip")
    if resume:
        if not os.path.exists(last):
            raise ValueError(f"--resume: no checkpoint at {last}")
        with open(os.path.join(ck, "state.json")) as fh:
            prev = json.load(fh)
        if (prev.get("algo"), prev.get("env"), prev.get("horizon", 20)) != (cfg.algo, cfg.env, cfg.horizon):
            raise ValueError(f"--resume: checkpoint is {prev.get('algo')} on {prev.get('env')} with horizon "
                             f"{prev.get('horizon', 20)}, not {cfg.algo} on {cfg.env} with horizon {cfg.horizon}")
        state.update(prev)
        state["resume_count"] = int(prev.get("resume_count", 0)) + 1
    state.update(algo=cfg.algo, env=cfg.env, horizon=cfg.horizon)
    venv = make_vec(cfg, state["resume_count"])
    eval_env = gym.make(cfg.env, horizon=cfg.horizon, split="validation")   # never the test split
    try:
        if resume:
            cls = sb3.PPO if cfg.algo == "ppo" else sb3.SAC
            model = cls.load(last, env=venv, device=cfg.device)
            rb = os.path.join(ck, "last_replay_buffer.pkl")
            if cfg.algo == "sac" and os.path.exists(rb):
                model.load_replay_buffer(rb)
            done = int(model.num_timesteps)
        else:
            torch.manual_seed(cfg.seed)
            model = build_model(cfg, venv, out)
            done = 0
        fmts = ["csv"]
        try:
            import tensorboard  # noqa: F401

            fmts.append("tensorboard")
        except ImportError:
            pass
        model.set_logger(configure(out if "tensorboard" not in fmts else out, fmts))
        state["t0"] = time.perf_counter()
        remaining = max(cfg.steps - done, 0)
        cb = _callback(cfg, out, eval_env, state, progress)
        if remaining:
            model.learn(total_timesteps=remaining, callback=cb, reset_num_timesteps=not resume)
        checkpoint(model, cfg, out, state)
        final_eval = evaluate_policy(model, eval_env, cfg.eval_episodes)
        wall = state["wall_s"] + time.perf_counter() - state["t0"]
        save_model_atomic(model, os.path.join(out, "final_model.zip"))
        conf = {"config": asdict(cfg), "timesteps": int(model.num_timesteps), "wall_s": wall,
                "resume_count": state["resume_count"],
                "train_seeds": {"first_reset": [train_seed(cfg.seed, r) for r in range(state["resume_count"] + 1)],
                                "n_envs": cfg.n_envs},
                "validation_seeds": [VALIDATION_SEED_BASE, VALIDATION_SEED_BASE + cfg.eval_episodes - 1],
                "test_seed_base": TEST_SEED_BASE, "final_eval": final_eval, "evals": state["evals"],
                "versions": {"python": platform.python_version(), "stable_baselines3": sb3.__version__,
                             "torch": torch.__version__, "gymnasium": gym.__version__, "numpy": np.__version__},
                "model": os.path.join(out, "final_model.zip")}
        atomic_write_json(os.path.join(out, "config.json"), conf)
        return conf
    finally:
        venv.close()
        eval_env.close()


# ---------------------------------------------------------------------------- CLI
def add_train(subparsers) -> argparse.ArgumentParser:
    d = TrainConfig("ppo", "", 1, "")
    p = subparsers.add_parser("train", help="train PPO or SAC (stable-baselines3) on a viewpoint env",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=ALGOS, required=True)
    p.add_argument("--env", required=True)
    p.add_argument("--steps", type=int, required=True, help="total env steps (over all envs)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--n-envs", type=int, default=d.n_envs)
    p.add_argument("--vec", choices=("auto", "subproc", "dummy"), default=d.vec)
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoints/last.zip")
    p.add_argument("--eval-every", type=int, default=d.eval_every)
    p.add_argument("--eval-episodes", type=int, default=d.eval_episodes)
    p.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every)
    p.add_argument("--learning-rate", type=float, default=d.learning_rate)
    p.add_argument("--gamma", type=float, default=d.gamma)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--n-steps", type=int, default=d.n_steps, help="PPO rollout length per env")
    p.add_argument("--n-epochs", type=int, default=d.n_epochs)
    p.add_argument("--ent-coef", type=float, default=d.ent_coef)
    p.add_argument("--buffer-size", type=int, default=d.buffer_size)
    p.add_argument("--learning-starts", type=int, default=d.learning_starts)
    p.add_argument("--torch-threads", type=int, default=d.torch_threads)
    p.add_argument("--horizon", type=int, default=d.horizon,
                   help="env steps per episode (1: learn to place the sensor in one shot)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_run)
    return p


def _run(args) -> int:
    cfg = TrainConfig(algo=args.algo, env=args.env, steps=args.steps, out=args.out, seed=args.seed,
                      n_envs=args.n_envs, vec=args.vec, eval_every=args.eval_every,
                      eval_episodes=args.eval_episodes, checkpoint_every=args.checkpoint_every,
                      learning_rate=args.learning_rate, gamma=args.gamma, batch_size=args.batch_size,
                      n_steps=args.n_steps, n_epochs=args.n_epochs, ent_coef=args.ent_coef,
                      buffer_size=args.buffer_size, learning_starts=args.learning_starts,
                      torch_threads=args.torch_threads, horizon=args.horizon)
    conf = train(cfg, resume=args.resume, progress=not args.no_progress)
    fe = conf["final_eval"]
    print(f"trained {cfg.algo} on {cfg.env}: {conf['timesteps']} steps in {conf['wall_s']:.1f} s; "
          f"held-out success {fe['success_rate']:.3f} [{fe['success_ci95_lo']:.3f}, {fe['success_ci95_hi']:.3f}] "
          f"(one-step {fe['one_step_success_rate']:.3f}) over {fe['episodes']} episodes")
    print(f"model: {conf['model']}")
    return 0
