"""The ``multi`` PPO loop: K independent policies trained together in one process.

Each policy is a :class:`mesh.learn.fast_ppo.FastPPO` learner — its own games
(:class:`mesh.learn.vecenv.OvercookedVecEnv`), partner, reward, seed, initialisation, network,
Adam, generator, learning-rate and entropy schedules, actor warm-up, clip range, value and
gradient-norm coefficients — and runs FastPPO's algorithm. What is shared is the work: in a rollout
step the K actors and critics are one batched matmul per layer (:func:`torch.baddbmm` over the K
stacked networks) and one batched sample; in an update each learner runs its own forward and
backward pass on its own minibatch (at these sizes the matmuls are compute-bound and K plain
Linear layers beat one batched matmul, see docs/benchmarks.md), while minibatch selection,
advantage normalisation (per policy), the clipped surrogate, value and entropy terms of all K are
one set of operations on (K, batch) tensors, and each learner's gradient-norm clipping and Adam
step are its own, as in FastPPO. Each learner draws its actions (the Gumbel noise of a rollout is
drawn at its start: the same numbers FastPPO draws step by step) and its minibatches from its own
generator.

So a policy's result does not depend on the other policies in the batch, beyond the floating-point
rounding of the batched matmuls of the rollout: trained alone (K = 1) it follows FastPPO's run for
the same seed to within float tolerance, and trained in a batch it follows itself trained alone
(``tests/learn/test_multi_ppo.py``). The settings that shape the arrays (games, rollout length,
epochs, minibatch size, network, horizon, total and checkpoint steps) must be equal in a batch
(:func:`check_batch`). Checkpoints are FastPPO's, one per work folder.

It is hand-written because no library batches independent PPO learners over separate
environments without vectorising the environments themselves (JaxMARL's way, in JAX).
:func:`train_many` is the entry point; it returns what :func:`mesh.learn.ppo.train_ppo` returns for
each policy (payload, curve, metrics) and writes each policy's ``curve.csv`` and checkpoint into its
own work folder.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mesh.env.agent import Agent
from mesh.errors import MeshError
from mesh.learn.fast_ppo import FastPPO, gae, save_checkpoint, set_schedules
from mesh.learn.ppo import (
    PPOConfig,
    PPOResult,
    _mean,
    _recorder,
    _truncate_curve,
    export_policy,
    init_actor_from_bc,
    read_curve,
)
from mesh.learn.shaping import TrainingReward
from mesh.learn.vecenv import OvercookedVecEnv
from mesh.threads import single_blas_thread

# the settings that give the arrays their shapes or the loop its length: equal within a batch
SHARED = ("n_envs", "n_steps", "n_epochs", "batch_size", "net_arch", "activation", "horizon", "total_steps",
          "checkpoint_every", "threads")


@dataclass
class PolicyJob:
    """One policy of a batch: what :func:`mesh.learn.ppo.train_ppo` takes for it."""

    layout: str
    partner: Agent
    config: PPOConfig
    workdir: Path
    init_policy: Any = None  # the BC network an ``init_actor="bc"`` actor starts from (default: the partner's)


def check_batch(configs: Sequence[PPOConfig]) -> None:
    """Raise :class:`MeshError` unless the configs can train in one batch (equal :data:`SHARED` settings)."""
    if not configs:
        raise MeshError("a batch of PPO policies needs at least one policy.")
    for cfg in configs:
        cfg.validate()
    for name in SHARED:
        values = {json.dumps(getattr(c, name), default=list) for c in configs}
        if len(values) > 1:
            raise MeshError(f"policies trained together need the same PPO setting {name}; got {sorted(values)}.")


class MultiPPO:
    """K :class:`FastPPO` learners (networks, optimisers, generators, schedules) whose rollouts and
    minibatch losses are computed together."""

    def __init__(self, venvs: Sequence[OvercookedVecEnv], configs: Sequence[PPOConfig]):
        check_batch(configs)
        self.trainers = [FastPPO(venv, cfg, cfg.total_steps) for venv, cfg in zip(venvs, configs, strict=True)]
        self.k = k = len(self.trainers)
        cfg0 = configs[0]
        n, t = cfg0.n_envs, cfg0.n_steps
        self.n_obs, self.n_actions = venvs[0].observation_space.shape[0], int(venvs[0].action_space.n)
        self.relu = cfg0.activation == "relu"
        # one buffer for all, each learner's buffers views of it (policy-major: its rollout is contiguous)
        self.obs = np.empty((k, t, n, self.n_obs), np.float32)
        self.actions = np.empty((k, t, n), np.int64)
        self.logp, self.values, self.rewards, self.dones = (np.empty((k, t, n), np.float32) for _ in range(4))
        for j, tr in enumerate(self.trainers):
            tr.obs, tr.actions, tr.logp = self.obs[j], self.actions[j], self.logp[j]
            tr.values, tr.rewards, tr.dones = self.values[j], self.rewards[j], self.dones[j]
        self.gamma = np.repeat(np.asarray([c.gamma for c in configs], np.float32), n)
        self.lam = np.repeat(np.asarray([c.gae_lambda for c in configs], np.float32), n)
        self.clip = torch.tensor([c.clip_range for c in configs], dtype=torch.float32)[:, None]
        self.vf_coef = torch.tensor([c.vf_coef for c in configs], dtype=torch.float32)

    @property
    def num_timesteps(self) -> int:
        return self.trainers[0].num_timesteps

    def set_schedules(self, steps_before: int) -> None:
        """Every learner's entropy bonus and actor warm-up (:func:`mesh.learn.fast_ppo.set_schedules`)."""
        for tr in self.trainers:
            set_schedules(tr, steps_before)

    # ---- rollout ----------------------------------------------------------------------------------

    def _stacked_layers(self) -> tuple[list, list]:
        """Actor and critic layers of all K networks as (K, in, out) weights and (K, 1, out) biases."""
        def stack(lins_of) -> list:
            per = [lins_of(tr.model) for tr in self.trainers]
            return [(torch.stack([ls[i].weight for ls in per]).transpose(1, 2).contiguous(),
                     torch.stack([ls[i].bias for ls in per])[:, None, :]) for i in range(len(per[0]))]

        return (stack(lambda m: m.actor_linears()),
                stack(lambda m: [x for x in m.vf if isinstance(x, torch.nn.Linear)] + [m.value_head]))

    def _forward(self, layers: list, x: torch.Tensor) -> torch.Tensor:
        for j, (w, b) in enumerate(layers):
            x = torch.baddbmm(b, x, w)
            if j < len(layers) - 1:
                x = torch.relu(x) if self.relu else torch.tanh(x)
        return x

    def collect(self) -> None:
        """``n_steps`` steps of every game of every learner, one batched forward pass per step."""
        t_len = self.obs.shape[1]
        n = self.obs.shape[2]
        with torch.inference_mode(), single_blas_thread():
            actor, critic = self._stacked_layers()
            # each learner's Gumbel noise for the rollout: the numbers FastPPO draws one step at a time
            u = torch.stack([torch.rand((t_len, n, self.n_actions), generator=tr.gen) for tr in self.trainers], dim=1)
            noise = torch.log(-torch.log(u.clamp_(min=1e-20)))
            cur = np.stack([tr.last_obs for tr in self.trainers]).astype(np.float32)
            for t in range(t_len):
                self.obs[:, t] = cur
                x = torch.from_numpy(cur)
                logp_all = torch.log_softmax(self._forward(actor, x), dim=2)
                act = torch.argmax(logp_all - noise[t], dim=2)
                self.actions[:, t] = act.numpy()
                self.logp[:, t] = logp_all.gather(2, act[:, :, None]).squeeze(2).numpy()
                self.values[:, t] = self._forward(critic, x).squeeze(2).numpy()
                for j, tr in enumerate(self.trainers):
                    tr.venv.step_async(self.actions[j, t])
                    cur[j], self.rewards[j, t], self.dones[j, t], _ = tr.venv.step_wait()
            last_values = self._forward(critic, torch.from_numpy(cur)).squeeze(2).numpy()
        for j, tr in enumerate(self.trainers):
            tr.last_obs, tr.last_values = cur[j].copy(), last_values[j].copy()
            tr.num_timesteps += t_len * n

    # ---- update -----------------------------------------------------------------------------------

    def update(self) -> None:
        """``n_epochs`` passes of minibatch PPO over the rollouts just collected: each learner's
        forward and backward pass on its own minibatch, the losses of all in one set of operations,
        each learner's gradient-norm clipping and Adam step (as :meth:`FastPPO.update`)."""
        trainers, k = self.trainers, self.k
        cfg0 = trainers[0].config
        for tr in trainers:
            cfg = tr.config
            progress_remaining = 1.0 - tr.num_timesteps / tr.total_timesteps
            for group in tr.opt.param_groups:
                group["lr"] = cfg.lr_final + (cfg.learning_rate - cfg.lr_final) * progress_remaining
        t_len, n = self.obs.shape[1], self.obs.shape[2]

        def time_major(a: np.ndarray) -> np.ndarray:  # (K, T, n) -> (T, K * n)
            return np.ascontiguousarray(a.transpose(1, 0, 2)).reshape(t_len, k * n)

        last_values = np.concatenate([tr.last_values for tr in trainers])
        adv, ret = gae(time_major(self.rewards), time_major(self.values), time_major(self.dones), last_values,
                       self.gamma, self.lam)

        def policy_major(a: np.ndarray) -> torch.Tensor:  # (T, K * n) -> (K * T * n,)
            return torch.from_numpy(np.ascontiguousarray(a.reshape(t_len, k, n).transpose(1, 0, 2)).reshape(-1))

        size = t_len * n
        obs = torch.from_numpy(self.obs.reshape(k * size, self.n_obs))
        acts, old_logp = torch.from_numpy(self.actions.reshape(-1)), torch.from_numpy(self.logp.reshape(-1))
        adv_t, ret_t = policy_major(adv), policy_major(ret)
        ent_coef = torch.tensor([tr.ent_coef for tr in trainers], dtype=torch.float32)
        params = [[p for p in tr.model.parameters() if p.requires_grad] for tr in trainers]
        offsets = (torch.arange(k) * size)[:, None]
        for _ in range(cfg0.n_epochs):
            perms = torch.stack([torch.randperm(size, generator=tr.gen) for tr in trainers]) + offsets
            for start in range(0, size, cfg0.batch_size):
                idx = perms[:, start:start + cfg0.batch_size].reshape(-1)
                b = idx.shape[0] // k
                x = obs.index_select(0, idx).view(k, b, self.n_obs)
                outs = [tr.model(x[j]) for j, tr in enumerate(trainers)]
                logits, values = torch.stack([o[0] for o in outs]), torch.stack([o[1] for o in outs])
                logp_all = torch.log_softmax(logits, dim=2)
                logp = logp_all.gather(2, acts.index_select(0, idx).view(k, b, 1)).squeeze(2)
                entropy = -(logp_all.exp() * logp_all).sum(dim=2)
                a = adv_t.index_select(0, idx).view(k, b)
                if b > 1:
                    a = (a - a.mean(dim=1, keepdim=True)) / (a.std(dim=1, keepdim=True) + 1e-8)
                ratio = torch.exp(logp - old_logp.index_select(0, idx).view(k, b))
                surrogate = torch.min(a * ratio, a * torch.clamp(ratio, 1 - self.clip, 1 + self.clip))
                pg_loss = -surrogate.mean(dim=1)
                v_loss = (ret_t.index_select(0, idx).view(k, b) - values).pow(2).mean(dim=1)
                # the sum's gradient in learner j's parameters is the gradient of j's own loss
                loss = (pg_loss - ent_coef * entropy.mean(dim=1) + self.vf_coef * v_loss).sum()
                for tr in trainers:
                    tr.opt.zero_grad(set_to_none=True)
                loss.backward()
                for tr, ps in zip(trainers, params, strict=True):
                    torch.nn.utils.clip_grad_norm_(ps, tr.config.max_grad_norm)
                    tr.opt.step()


def _resume_point(jobs: Sequence[PolicyJob]) -> tuple[int, list[float], list[dict]] | None:
    """(env steps, each policy's earlier wall seconds, each checkpoint's contents) when every job's
    folder holds a checkpoint of this loop with its config at the same step; else None (the batch
    starts afresh). The contents are read once, here, and handed to ``load_state``."""
    steps, walls, states = set(), [], []
    for job in jobs:
        ckpt, meta_path = Path(job.workdir) / "checkpoint.pt", Path(job.workdir) / "checkpoint.json"
        if not (ckpt.exists() and meta_path.exists()):
            return None
        meta = json.loads(meta_path.read_text())
        if meta.get("config") != job.config.to_dict():
            return None
        # the steps of checkpoint.pt itself: a batch killed while writing its checkpoints leaves some
        # a checkpoint ahead of the others (or of their .json), and then starts afresh
        states.append(torch.load(ckpt, weights_only=False))
        steps.add(int(states[-1]["num_timesteps"]))
        steps.add(int(meta["env_steps"]))
        walls.append(float(meta["wall_s"]))
    return (steps.pop(), walls, states) if len(steps) == 1 else None


def save_checkpoints(trainer: MultiPPO, jobs: Sequence[PolicyJob], walls: Sequence[float]) -> None:
    """Each learner's checkpoint in its work folder, as the fast loop writes it (its config says ``multi``)."""
    for tr, job, wall in zip(trainer.trainers, jobs, walls, strict=True):
        save_checkpoint(tr, Path(job.workdir), job.config, wall)


def train_many(jobs: Sequence[PolicyJob], progress: Callable[[int, dict], None] | None = None) -> list[PPOResult]:
    """Train every job's policy together (:class:`MultiPPO`); resume when every folder holds a
    checkpoint of this batch. Returns each policy's :class:`mesh.learn.ppo.PPOResult`, as
    :func:`mesh.learn.ppo.train_ppo` would (``train_wall_s`` is the batch's wall time, shared)."""
    jobs = [replace(job, config=replace(job.config, loop="multi")) for job in jobs]  # the loop that trained them
    configs = [job.config for job in jobs]
    check_batch(configs)
    torch.set_num_threads(configs[0].threads)
    venvs = [OvercookedVecEnv(job.layout, job.partner, TrainingReward(job.config.reward), n_envs=job.config.n_envs,
                              horizon=job.config.horizon, seed=job.config.seed) for job in jobs]
    trainer = MultiPPO(venvs, configs)
    for job in jobs:
        Path(job.workdir).mkdir(parents=True, exist_ok=True)
    resume = _resume_point(jobs)
    start_steps, walls0 = (resume[0], resume[1]) if resume else (0, [0.0] * len(jobs))
    for j, job in enumerate(jobs):
        curve = Path(job.workdir) / "curve.csv"
        if start_steps:
            trainer.trainers[j].load_state(resume[2][j])
            venvs[j].env_steps = start_steps
            venvs[j].seed(job.config.seed + start_steps)
            _truncate_curve(curve, start_steps)
        else:
            curve.unlink(missing_ok=True)
            if job.config.init_actor == "bc":
                bc = job.init_policy if job.init_policy is not None else getattr(job.partner, "policy", None)
                if bc is None or not hasattr(bc, "mean"):
                    raise MeshError("init_actor 'bc' needs a BC policy to start from; the partner has none.")
                init_actor_from_bc(trainer.trainers[j].model, bc, venvs[j].obs_scale)
    if start_steps:
        for tr in trainer.trainers:
            tr.last_obs = tr.venv.reset()
    t0 = time.perf_counter()
    states = [{"t0": t0, "wall0": walls0[j], "last_t": t0, "last_steps": start_steps, "last_eval": start_steps,
               "rows": []} for j in range(len(jobs))]
    records = [_recorder(venvs[j], job.config, Path(job.workdir),
                         None if progress is None else (lambda row, j=j: progress(j, row)),
                         states[j], job.layout, None, 1, lambda: None) for j, job in enumerate(jobs)]
    cfg0 = configs[0]
    last_ckpt = start_steps
    while trainer.num_timesteps < cfg0.total_steps:
        trainer.set_schedules(trainer.num_timesteps)
        trainer.collect()
        trainer.update()
        for j, record in enumerate(records):
            record(trainer.num_timesteps, trainer.trainers[j].ent_coef)
        if trainer.num_timesteps - last_ckpt >= cfg0.checkpoint_every:
            save_checkpoints(trainer, jobs, [w + time.perf_counter() - t0 for w in walls0])
            last_ckpt = trainer.num_timesteps
    out = []
    for j, job in enumerate(jobs):
        wall_s = walls0[j] + (time.perf_counter() - t0)
        curve = read_curve(Path(job.workdir) / "curve.csv")
        tail = curve[-max(1, len(curve) // 10):] if curve else []
        steps = int(trainer.num_timesteps)
        metrics = {"env_steps": steps, "train_wall_s": round(wall_s, 1),
                   "env_steps_per_s": round(steps / wall_s, 1) if wall_s > 0 else None,
                   "resumed_from": start_steps, "loop": "multi", "together": len(jobs),
                   "final_soups_mean": _mean([r["soups_mean"] for r in tail]),
                   "final_soups_p0": _mean([r.get("soups_p0", math.nan) for r in tail]),
                   "final_soups_p1": _mean([r.get("soups_p1", math.nan) for r in tail])}
        out.append(PPOResult(export_policy(trainer.trainers[j].model, job.config, job.layout), curve, metrics))
    return out


def batches(items: Sequence[Any], together: int) -> list[list[Any]]:
    """``items`` in consecutive batches of at most ``together`` (1: one at a time)."""
    if together < 1:
        raise MeshError(f"--together must be at least 1, got {together}.")
    return [list(items[i:i + together]) for i in range(0, len(items), together)]


__all__ = ["PolicyJob", "MultiPPO", "SHARED", "check_batch", "train_many", "save_checkpoints", "batches"]
