"""``mesh bench train``: PPO environment steps per second end to end, the loops side by side.

The same PPO run (the pipeline's default settings, on cramped room, partner ``bc_all`` when the
library has it, else ``random``) with the ``sb3`` loop (stable-baselines3), the ``fast`` loop
(:mod:`mesh.learn.fast_ppo`), the ``overlap`` loop (:mod:`mesh.learn.overlap_ppo`) and, as
``overlap_help``, the overlap loop with its worker helping with the update when that is faster
(``OverlapPPO(helper="auto")``, what ``mesh train`` runs by default; the same run), while ``overlap``
is timed with the learner alone (``helper="never"``), after a warm-up rollout and update of each. The timed rollouts alternate between the loops, one rollout and
update of each per round, so that the load of a shared machine falls on all alike and cancels in
their ratios to ``sb3`` (``speedup``). ``env_steps_per_s`` counts every env step over the whole loop
(rollouts and gradient updates); the rollout and update shares are timed around SB3's
``collect_rollouts`` and ``train`` and the fast loop's ``collect`` and ``update``; for ``overlap``,
whose rollout runs in its worker during the update, ``rollout_share`` is the time spent waiting for
the worker after the update, and ``critic_parts_in_worker`` the share of minibatches whose critic
gradient the worker computed. ``env_only_steps_per_s`` is the VecEnv alone (engine, features,
partner, reward) under random learner actions.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import platform
import time
from dataclasses import replace
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO

from mesh.agents import make_agent
from mesh.agents.library import load
from mesh.errors import MeshError
from mesh.learn.fast_ppo import FastPPO
from mesh.learn.multi_ppo import MultiPPO
from mesh.learn.overlap_ppo import OverlapPPO
from mesh.learn.pipeline import PipelineConfig, ppo_config
from mesh.learn.shaping import TrainingReward
from mesh.learn.vecenv import OvercookedVecEnv

LOOPS = ("sb3", "fast", "overlap", "overlap_help")
OVERLAPS = {"overlap": "never", "overlap_help": "auto"}  # the OverlapPPO helper setting of each
TRAINING_DEFAULT = "overlap_help"  # the arm that runs as `mesh train` does (PPOConfig.loop "overlap", helper "auto")


def _partner(layout: str):
    try:
        return load("bc_all", layout, protocol="train", seed=1), "bc_all"
    except MeshError:
        return make_agent("random", None, seed=1), "random"


def _sb3_model(venv, cfg):
    act = torch.nn.ReLU if cfg.activation == "relu" else torch.nn.Tanh
    return PPO("MlpPolicy", venv, learning_rate=cfg.learning_rate, n_steps=cfg.n_steps, batch_size=cfg.batch_size,
               n_epochs=cfg.n_epochs, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range,
               ent_coef=cfg.ent_coef, seed=0, device="cpu", verbose=0,
               policy_kwargs={"net_arch": {"pi": list(cfg.net_arch), "vf": list(cfg.net_arch)}, "activation_fn": act})


def _timed(fn, times: dict[str, float], key: str):
    def wrapper(*a, **k):
        t = time.perf_counter()
        out = fn(*a, **k)
        times[key] += time.perf_counter() - t
        return out
    return wrapper


def _figures(steps: int, wall: float, times: dict[str, float], epochs: int) -> dict[str, Any]:
    return {"env_steps_per_s": round(steps / wall, 1),
            "rollout_steps_per_s": round(steps / times["collect"], 1) if times["collect"] else None,
            "update_samples_per_s": round(steps * epochs / times["train"], 1) if times["train"] else None,
            "rollout_share": round(times["collect"] / wall, 3), "update_share": round(times["train"] / wall, 3),
            "timed_s": round(wall, 2)}


def run_train_bench(quick: bool = False, layout: str = "cramped_room", rollouts: int | None = None,
                    n_envs: int | None = None, threads: int | None = None) -> dict[str, Any]:
    """Time PPO training with both loops; ``quick`` keeps it within about a minute on two cores."""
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
    torch.distributions.Distribution.set_default_validate_args(False)  # as train_ppo
    venvs = {}
    for loop in LOOPS:
        partner, partner_name = _partner(layout)
        venvs[loop] = OvercookedVecEnv(layout, partner, TrainingReward(cfg.reward), n_envs=cfg.n_envs,
                                       horizon=cfg.horizon, seed=0)
    # the VecEnv alone
    venv = venvs["sb3"]
    venv.reset()
    acts = np.random.default_rng(0).integers(0, 6, (cfg.n_steps, cfg.n_envs))
    for a in acts[:20]:
        venv.step(a)
    t0 = time.perf_counter()
    for a in acts:
        venv.step(a)
    env_only = cfg.n_steps * cfg.n_envs / (time.perf_counter() - t0)
    per_roll = cfg.n_steps * cfg.n_envs
    times = {loop: {"collect": 0.0, "train": 0.0} for loop in LOOPS}
    walls = dict.fromkeys(LOOPS, 0.0)
    model = _sb3_model(venvs["sb3"], cfg)
    model.learn(per_roll)  # warm-up: first rollout and update
    model.collect_rollouts = _timed(model.collect_rollouts, times["sb3"], "collect")
    model.train = _timed(model.train, times["sb3"], "train")
    fast = FastPPO(venvs["fast"], cfg, per_roll * (n_roll + 1))
    fast.collect()
    fast.update()
    fast.collect = _timed(fast.collect, times["fast"], "collect")
    fast.update = _timed(fast.update, times["fast"], "train")
    overlaps = {loop: OverlapPPO(venvs[loop], cfg, per_roll * (n_roll + 2), helper=helper)
                for loop, helper in OVERLAPS.items()}
    try:
        for loop, overlap in overlaps.items():
            overlap.request()
            overlap.receive()
            overlap.request()  # the next rollout, collected during the update on this one
            overlap.prepare()
            overlap.update()
            overlap.critic_parts = [0, 0]
            overlap.update = _timed(overlap.update, times[loop], "train")
            overlap.receive = _timed(overlap.receive, times[loop], "collect")
        for _ in range(n_roll):
            t0 = time.perf_counter()
            model.learn(per_roll, reset_num_timesteps=False)
            walls["sb3"] += time.perf_counter() - t0
            t0 = time.perf_counter()
            fast.collect()
            fast.update()
            walls["fast"] += time.perf_counter() - t0
            for loop, overlap in overlaps.items():
                t0 = time.perf_counter()
                overlap.receive()
                overlap.request()  # the worker collects the next rollout during this update
                overlap.prepare()
                overlap.update()
                walls[loop] += time.perf_counter() - t0
    finally:
        for overlap in overlaps.values():
            overlap.close()
    steps = per_roll * n_roll
    loops = {loop: _figures(steps, walls[loop], times[loop], cfg.n_epochs) for loop in LOOPS}
    for loop, overlap in overlaps.items():
        loops[loop]["rollout_steps_per_s"] = None  # its rollouts run beside the updates: only the wait is timed
        loops[loop]["critic_parts_in_worker"] = round(overlap.critic_parts[1] / max(1, sum(overlap.critic_parts)), 3)
    return {
        "loops": loops,
        "speedup": {loop: round(loops[loop]["env_steps_per_s"] / loops["sb3"]["env_steps_per_s"], 2)
                    for loop in LOOPS[1:]},
        "training_default": TRAINING_DEFAULT,
        "env_only_steps_per_s": round(env_only, 1), "timed_env_steps": steps,
        "layout": layout, "partner": partner_name, "n_envs": cfg.n_envs, "n_steps": cfg.n_steps,
        "batch_size": cfg.batch_size, "n_epochs": cfg.n_epochs, "net_arch": list(cfg.net_arch),
        "torch_threads": cfg.threads, "quick": quick,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "torch": torch.__version__,
                    "load_avg_1m": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None},
        "total_s": round(time.perf_counter() - t_start, 1),
    }




def run_population_bench(k: int, quick: bool = False, layout: str = "cramped_room", rollouts: int | None = None,
                         n_envs: int | None = None, loops: tuple[str, ...] = ("fast", "overlap"),
                         processes: int = 2) -> dict[str, Any]:
    """``k`` policies (seeds 0..k-1, each its own ``bc_all`` partner) trained one after another with each
    of ``loops`` against the same ``k`` trained together (:mod:`mesh.learn.multi_ppo`), same steps;
    with ``processes`` > 1 also the ``k`` split into that many batches, each in its own process
    (as ``--workers`` runs them).

    Rounds alternate: one rollout and update of every policy one at a time with each loop, then one of
    the batch (then one of the split batches, side by side), so that a shared machine's load falls on
    all alike; ``speedup`` is one-at-a-time wall / together wall, per loop."""
    t_start = time.perf_counter()
    load_start = round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None
    cfg = ppo_config(PipelineConfig(layouts=[layout]), layout)
    if n_envs:
        cfg.n_envs = int(n_envs)
    if quick:
        cfg.n_steps = 128
    cfg.batch_size = min(cfg.batch_size, cfg.n_envs * cfg.n_steps)
    n_roll = rollouts or 3
    torch.set_num_threads(cfg.threads)
    configs = [replace(cfg, seed=s) for s in range(k)]

    def venvs() -> list[OvercookedVecEnv]:
        return [OvercookedVecEnv(layout, _partner(layout)[0], TrainingReward(c.reward), n_envs=c.n_envs,
                                 horizon=c.horizon, seed=c.seed) for c in configs]

    total = cfg.n_steps * cfg.n_envs * (n_roll + 2)
    singles = {"fast": [FastPPO(v, c, total) for v, c in zip(venvs(), configs, strict=True)]}
    if "overlap" in loops:
        singles["overlap"] = [OverlapPPO(v, c, total) for v, c in zip(venvs(), configs, strict=True)]
    singles = {loop: singles[loop] for loop in loops}
    multi = MultiPPO(venvs(), configs)
    for tr in multi.trainers:
        tr.total_timesteps = total
    split_arms = _SplitBatch(layout, configs, total, processes) if processes > 1 else None
    walls = dict.fromkeys([*loops, "together"] + ([f"together_{processes}proc"] if split_arms else []), 0.0)
    split = {"fast": [0.0, 0.0], "together": [0.0, 0.0]}  # seconds in rollouts, in updates

    try:
        for loop, trainers in singles.items():  # warm-up: first rollout and update
            for tr in trainers:
                if loop == "fast":
                    tr.collect()
                else:
                    tr.request()
                    tr.receive()
                    tr.prepare()
                tr.update()
        multi.collect()
        multi.update()
        for _ in range(n_roll):
            for loop, trainers in singles.items():
                t0 = time.perf_counter()
                for tr in trainers:
                    if loop == "fast":
                        t1 = time.perf_counter()
                        tr.collect()
                        t2 = time.perf_counter()
                        tr.update()
                        split["fast"][0] += t2 - t1
                        split["fast"][1] += time.perf_counter() - t2
                    else:
                        tr.request()  # the worker collects the next rollout during this update
                        tr.update()
                        tr.receive()
                        tr.prepare()
                walls[loop] += time.perf_counter() - t0
            t0 = time.perf_counter()
            multi.collect()
            t2 = time.perf_counter()
            multi.update()
            walls["together"] += time.perf_counter() - t0
            split["together"][0] += t2 - t0
            split["together"][1] += time.perf_counter() - t2
            if split_arms:
                t0 = time.perf_counter()
                split_arms.round()
                walls[f"together_{processes}proc"] += time.perf_counter() - t0
    finally:
        if split_arms:
            split_arms.close()
        for tr in singles.get("overlap", []):
            tr.close()
    steps = k * cfg.n_steps * cfg.n_envs * n_roll
    return {
        "k": k, "env_steps_per_s": {name: round(steps / w, 1) for name, w in walls.items()},
        "wall_s": {name: round(w, 2) for name, w in walls.items()},
        "speedup": {loop: round(walls[loop] / walls["together"], 2) for loop in loops},
        "speedup_split": ({loop: round(walls[loop] / walls[f"together_{processes}proc"], 2) for loop in loops}
                          if split_arms else None),
        "rollout_speedup": round(split["fast"][0] / split["together"][0], 2) if "fast" in loops else None,
        "update_speedup": round(split["fast"][1] / split["together"][1], 2) if "fast" in loops else None,
        "timed_env_steps": steps, "layout": layout, "n_envs": cfg.n_envs, "n_steps": cfg.n_steps,
        "batch_size": cfg.batch_size, "quick": quick, "load_avg_1m_start": load_start,
        "load_avg_1m": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
        "total_s": round(time.perf_counter() - t_start, 1),
    }


def _split_worker(conn, layout: str, configs: list, total: int) -> None:
    """One process of the split arm: a MultiPPO of its configs, one rollout and update per message."""
    torch.set_num_threads(configs[0].threads)
    venvs = [OvercookedVecEnv(layout, _partner(layout)[0], TrainingReward(c.reward), n_envs=c.n_envs,
                              horizon=c.horizon, seed=c.seed) for c in configs]
    multi = MultiPPO(venvs, configs)
    for tr in multi.trainers:
        tr.total_timesteps = total
    conn.send("ready")
    while conn.recv():
        multi.collect()
        multi.update()
        conn.send("done")


class _SplitBatch:
    """The batch split over ``processes`` worker processes, stepped together (warm-up included)."""

    def __init__(self, layout: str, configs: list, total: int, processes: int):
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        self.conns, self.procs = [], []
        for part in np.array_split(np.arange(len(configs)), processes):
            if not len(part):
                continue
            mine, theirs = ctx.Pipe()
            proc = ctx.Process(target=_split_worker, args=(theirs, layout, [configs[i] for i in part], total),
                               daemon=True)
            proc.start()
            self.conns.append(mine)
            self.procs.append(proc)
        for conn in self.conns:
            conn.recv()
        self.round()  # warm-up

    def round(self) -> None:
        for conn in self.conns:
            conn.send(True)
        for conn in self.conns:
            conn.recv()

    def close(self) -> None:
        for conn, proc in zip(self.conns, self.procs, strict=True):
            conn.send(False)
            proc.join(timeout=10)


__all__ = ["run_train_bench", "run_population_bench", "LOOPS"]
