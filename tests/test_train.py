"""``agents.train``: the options and the resume check come from TrainConfig's fields, the logger's
layout (TensorBoard under ``tb/``), settings used as given or rejected, never silently changed."""
import argparse
import os
from dataclasses import MISSING, fields

import gymnasium as gym
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import envs  # noqa: F401
from agents import train as T
from agents import train_config as C
from agents.cli import main

FIXED = "CSpaceGym/ViewpointSearch-v0"


def _parser():
    ap = argparse.ArgumentParser()
    sub = T.add_train(ap.add_subparsers(dest="command"))
    return ap, sub


def test_every_field_is_an_option_with_the_dataclass_default_and_help():
    ap, sub = _parser()
    args = ap.parse_args(["train", "--algo", "sac", "--env", FIXED, "--steps", "5", "--out", "o"])
    cfg = T.TrainConfig.from_args(args)
    for f in fields(T.TrainConfig):
        if f.default is not MISSING:
            assert getattr(cfg, f.name) == f.default, f.name
    assert cfg.net_arch == (256, 256) and (cfg.algo, cfg.env, cfg.steps, cfg.out) == ("sac", FIXED, 5, "o")
    args = ap.parse_args(["train", "--algo", "ppo", "--env", FIXED, "--steps", "5", "--out", "o",
                          "--net-arch", "32", "16", "--gamma", "0", "--device", "cpu", "--n-envs", "3",
                          "--learning-starts", "7", "--horizon", "1"])
    cfg = T.TrainConfig.from_args(args)
    assert (cfg.net_arch, cfg.gamma, cfg.n_envs, cfg.learning_starts, cfg.horizon) == ((32, 16), 0.0, 3, 7, 1)
    assert isinstance(cfg.gamma, float) and isinstance(cfg.n_envs, int)
    text = " ".join(sub.format_help().split())
    for f in fields(T.TrainConfig):
        assert "--" + f.name.replace("_", "-") in text
        assert " ".join(f.metadata["help"].split()) in text, f.name
    with pytest.raises(SystemExit):                       # choices come from the field
        ap.parse_args(["train", "--algo", "dqn", "--env", FIXED, "--steps", "5", "--out", "o"])
    with pytest.raises(SystemExit):                       # fields without a default are required
        ap.parse_args(["train", "--algo", "ppo", "--env", FIXED, "--steps", "5"])


def test_resume_check_covers_exactly_the_fixed_fields():
    cfg = T.TrainConfig("ppo", FIXED, 100, "o")
    saved = C.fixed_settings(cfg)
    assert set(saved) == {f.name for f in fields(cfg) if f.metadata["fixed"]}
    assert {"algo", "env", "horizon", "gamma", "net_arch", "batch_size"} <= set(saved)
    assert C.resume_mismatch(cfg, saved) == []
    other = T.TrainConfig("ppo", FIXED, 999, "elsewhere", seed=3, eval_every=5, n_envs=1)   # free settings
    assert C.resume_mismatch(other, saved) == []
    changed = T.TrainConfig("ppo", FIXED, 100, "o", gamma=0.5, net_arch=(8,), horizon=1)
    diff = C.resume_mismatch(changed, saved)
    assert len(diff) == 3 and any(d.startswith("--gamma: checkpoint 0.99") for d in diff)
    assert any(d.startswith("--net-arch: checkpoint [256, 256], requested [8]") for d in diff)
    # an older state.json without a key was written with the field's default
    assert C.resume_mismatch(cfg, {"algo": "ppo", "env": FIXED}) == []
    assert C.resume_mismatch(changed, {"algo": "ppo", "env": FIXED}) == diff


def test_tensorboard_files_go_under_tb(tmp_path, monkeypatch):
    import stable_baselines3.common.logger as sblog

    made = []
    real = sblog.make_output_format

    def record(fmt, log_dir, log_suffix=""):
        made.append((fmt, log_dir))
        return real("csv" if fmt == "tensorboard" else fmt, log_dir, log_suffix)  # tensorboard is optional

    monkeypatch.setattr(sblog, "make_output_format", record)
    out = str(tmp_path / "run")
    logger = T.make_logger(out, tensorboard=True)
    assert made == [("csv", out), ("tensorboard", os.path.join(out, "tb"))]
    logger.record("x", 1.0)
    logger.dump(1)
    logger.close()
    assert (tmp_path / "run" / "progress.csv").exists() and (tmp_path / "run" / "tb").is_dir()
    made.clear()
    T.make_logger(str(tmp_path / "plain"), tensorboard=False).close()
    assert made == [("csv", str(tmp_path / "plain"))]


def test_sac_batch_size_is_used_as_given_and_bad_sizes_are_rejected(tmp_path, capsys):
    venv = DummyVecEnv([lambda: gym.make(FIXED)])
    try:
        cfg = T.TrainConfig("sac", FIXED, 100, str(tmp_path), batch_size=16, buffer_size=5000, net_arch=(8,))
        cfg.validate()
        model = T.build_model(cfg, venv)
        assert model.batch_size == 16 and model.buffer_size == 1000           # buffer capped at max(steps, 1000)
        assert T.model_settings(model)["batch_size"] == 16
    finally:
        venv.close()
    for algo, bs in (("sac", 0), ("ppo", 1)):
        with pytest.raises(ValueError, match="--batch-size must be >= "):
            T.TrainConfig(algo, FIXED, 100, str(tmp_path), batch_size=bs).validate()
    with pytest.raises(ValueError, match="larger than a PPO rollout"):
        T.TrainConfig("ppo", FIXED, 100, str(tmp_path), batch_size=600, n_steps=256, n_envs=2).validate()
    out = tmp_path / "never"
    rc = main(["train", "--algo", "ppo", "--env", FIXED, "--steps", "10", "--out", str(out), "--batch-size", "1"])
    assert rc == 2 and "--batch-size must be >= 2 for ppo" in capsys.readouterr().err
    assert not out.exists()                                 # nothing written for a rejected config
