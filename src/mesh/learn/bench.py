"""``mesh bench train``: PPO environment steps per second end to end, and where the time goes.

One PPO run (the pipeline's default settings, on cramped room, partner ``bc_all`` when the library
has it, else ``random``) after a warm-up rollout: ``env_steps_per_s`` counts every env step over
the whole loop (rollouts and gradient updates). The rollout and update shares are timed by wrapping
SB3's ``collect_rollouts`` and ``train``; ``env_only_steps_per_s`` is the VecEnv alone (engine,
features, partner, reward) under random learner actions.
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO

from mesh.agents import make_agent
from mesh.agents.library import load
from mesh.errors import MeshError
from mesh.learn.pipeline import PipelineConfig, ppo_config
from mesh.learn.shaping import TrainingReward
from mesh.learn.vecenv import OvercookedVecEnv


def _partner(layout: str):
    try:
        return load("bc_all", layout, protocol="train", seed=1), "bc_all"
    except MeshError:
        return make_agent("random", None, seed=1), "random"


def run_train_bench(quick: bool = False, layout: str = "cramped_room", rollouts: int | None = None,
                    n_envs: int | None = None, threads: int | None = None) -> dict[str, Any]:
    """Time PPO training; ``quick`` keeps it within about 45 s on two cores."""
    t_start = time.perf_counter()
    cfg = ppo_config(PipelineConfig(layouts=[layout]), layout)
    if n_envs:
        cfg.n_envs = int(n_envs)
        cfg.batch_size = min(cfg.batch_size, cfg.n_envs * cfg.n_steps)
    if threads:
        cfg.threads = int(threads)
    if quick:
        cfg.n_steps = 128  # 128 x 128 games = 8 minibatches of 2048
        cfg.batch_size = min(cfg.batch_size, cfg.n_envs * cfg.n_steps)
    n_roll = rollouts or 6
    torch.set_num_threads(cfg.threads)
    partner, partner_name = _partner(layout)
    venv = OvercookedVecEnv(layout, partner, TrainingReward(cfg.reward), n_envs=cfg.n_envs, horizon=cfg.horizon,
                            seed=0)
    # the VecEnv alone
    venv.reset()
    acts = np.random.default_rng(0).integers(0, 6, (cfg.n_steps, cfg.n_envs))
    for a in acts[:20]:
        venv.step(a)
    t0 = time.perf_counter()
    for a in acts:
        venv.step(a)
    env_only = cfg.n_steps * cfg.n_envs / (time.perf_counter() - t0)
    act = torch.nn.ReLU if cfg.activation == "relu" else torch.nn.Tanh
    model = PPO("MlpPolicy", venv, learning_rate=cfg.learning_rate, n_steps=cfg.n_steps, batch_size=cfg.batch_size,
                n_epochs=cfg.n_epochs, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range,
                ent_coef=cfg.ent_coef, seed=0, device="cpu", verbose=0,
                policy_kwargs={"net_arch": {"pi": list(cfg.net_arch), "vf": list(cfg.net_arch)},
                               "activation_fn": act})
    per_roll = cfg.n_steps * cfg.n_envs
    model.learn(per_roll)  # warm-up: first rollout and update
    times = {"collect": 0.0, "train": 0.0}

    def timed(fn, key):
        def wrapper(*a, **k):
            t = time.perf_counter()
            out = fn(*a, **k)
            times[key] += time.perf_counter() - t
            return out
        return wrapper

    model.collect_rollouts = timed(model.collect_rollouts, "collect")
    model.train = timed(model.train, "train")
    t0 = time.perf_counter()
    model.learn(per_roll * n_roll, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    steps = per_roll * n_roll
    return {
        "env_steps_per_s": round(steps / wall, 1),
        "rollout_steps_per_s": round(steps / times["collect"], 1) if times["collect"] else None,
        "update_samples_per_s": round(steps * cfg.n_epochs / times["train"], 1) if times["train"] else None,
        "rollout_share": round(times["collect"] / wall, 3), "update_share": round(times["train"] / wall, 3),
        "env_only_steps_per_s": round(env_only, 1),
        "timed_env_steps": steps, "timed_s": round(wall, 2),
        "layout": layout, "partner": partner_name, "n_envs": cfg.n_envs, "n_steps": cfg.n_steps,
        "batch_size": cfg.batch_size, "n_epochs": cfg.n_epochs, "net_arch": list(cfg.net_arch),
        "torch_threads": cfg.threads, "quick": quick,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "torch": torch.__version__,
                    "load_avg_1m": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None},
        "total_s": round(time.perf_counter() - t_start, 1),
    }


__all__ = ["run_train_bench"]
