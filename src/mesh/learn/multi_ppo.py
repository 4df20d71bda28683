"""The ``multi`` PPO loop: K independent policies trained together in one process.

Each policy is :class:`mesh.learn.fast_ppo.FastPPO`'s algorithm with its own games
(:class:`mesh.learn.vecenv.OvercookedVecEnv`), partner, reward, seed, initialisation,
learning-rate and entropy schedules, actor warm-up, clip range, value and gradient-norm
coefficients. What is shared is the work: the K networks are stacked (every layer one batched
matmul, :func:`torch.baddbmm`, over the K policies), a rollout step is one forward pass for all K,
and a minibatch is one forward, one backward and one optimiser step for all K. The policies'
parameters sit in one flat tensor, each layer a contiguous (K, in, out) view of it, so that the
gradient-norm clipping (per policy), Adam (elementwise, with per-policy learning rates and step
counts: K Adams) and the warm-up mask are a few whole-tensor operations. Advantages are
normalised per policy and minibatch; each policy draws its actions and minibatches from its own
generator seeded as FastPPO seeds it.

So a policy's result does not depend on the other policies in the batch, beyond the floating-point
rounding of batched matmuls and of the hand-written Adam (the same formula as torch's): trained
alone (K = 1) it follows FastPPO's run for the same seed to within float tolerance, and trained in
a batch it follows itself trained alone (``tests/learn/test_multi_ppo.py``). The settings that
shape the arrays (games, rollout length, epochs, minibatch size, network, horizon, total and
checkpoint steps) must be equal in a batch (:func:`check_batch`).

It is hand-written because no library batches independent PPO learners over separate
environments without vectorising the environments themselves (JaxMARL's way, in JAX).
:func:`train_many` is the entry point; it returns what :func:`mesh.learn.ppo.train_ppo` returns for
each policy (payload, curve, metrics) and writes each policy's ``curve.csv`` and checkpoint into its
own work folder.
"""

from __future__ import annotations

import io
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
from mesh.learn.fast_ppo import build_actor_critic, gae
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
from mesh.paths import atomic_write_bytes, atomic_write_text
from mesh.threads import single_blas_thread

# the settings that give the arrays their shapes or the loop its length: equal within a batch
SHARED = ("n_envs", "n_steps", "n_epochs", "batch_size", "net_arch", "activation", "horizon", "total_steps",
          "checkpoint_every", "threads")
BETAS, EPS = (0.9, 0.999), 1e-5  # Adam as FastPPO's (torch defaults, eps 1e-5 as SB3)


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


class _Stack:
    """Where each layer of the K stacked actor-critics lies in the flat parameter tensor.

    Layer-major: a layer's weights for all K policies, (K, in, out), then its biases (K, 1, out), so
    every view is contiguous. Actor layers (hidden policy layers, action head) come first."""

    def __init__(self, k: int, n_obs: int, n_actions: int, arch: tuple[int, ...]):
        self.k = k
        dims = [n_obs, *arch]
        self.actor = [(dims[i], dims[i + 1]) for i in range(len(arch))] + [(arch[-1], n_actions)]
        self.critic = [(dims[i], dims[i + 1]) for i in range(len(arch))] + [(arch[-1], 1)]
        self.spans: list[tuple[int, int, int, int]] = []  # (weight offset, bias offset, in, out) per layer
        owner, actor_mask, off = [], [], 0
        for j, (n_in, n_out) in enumerate(self.actor + self.critic):
            self.spans.append((off, off + k * n_in * n_out, n_in, n_out))
            for size in (n_in * n_out, n_out):
                owner.append(torch.arange(k).repeat_interleave(size))
                actor_mask.append(torch.full((k * size,), j < len(self.actor)))
            off += k * (n_in * n_out + n_out)
        self.size = off
        self.owner = torch.cat(owner)  # the policy each element belongs to
        self.is_actor = torch.cat(actor_mask)

    def layers(self, flat: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        k = self.k
        return [(flat[w:w + k * i * o].view(k, i, o), flat[b:b + k * o].view(k, 1, o)) for w, b, i, o in self.spans]

    def load(self, flat: torch.Tensor, k: int, model) -> None:
        """Write one ``build_actor_critic`` network into policy ``k``'s slots."""
        with torch.no_grad():
            for (w, b), lin in zip(self.layers(flat), _linears(model), strict=True):
                w[k].copy_(lin.weight.T)
                b[k, 0].copy_(lin.bias)

    def module(self, flat: torch.Tensor, k: int, config: PPOConfig, n_obs: int, n_actions: int):
        """Policy ``k`` as a ``build_actor_critic`` network (for export and BC initialisation)."""
        model = build_actor_critic(n_obs, n_actions, tuple(config.net_arch), config.activation)
        with torch.no_grad():
            for (w, b), lin in zip(self.layers(flat), _linears(model), strict=True):
                lin.weight.copy_(w[k].T)
                lin.bias.copy_(b[k, 0])
        return model


def _linears(model) -> list:
    """Actor layers then critic layers of a ``build_actor_critic`` network, in :class:`_Stack`'s order."""
    critic = [m for m in model.vf if isinstance(m, torch.nn.Linear)] + [model.value_head]
    return model.actor_linears() + critic


class MultiPPO:
    """K FastPPO learners as one stacked network, one flat Adam and K VecEnvs."""

    def __init__(self, venvs: Sequence[OvercookedVecEnv], configs: Sequence[PPOConfig]):
        check_batch(configs)
        self.venvs, self.configs = list(venvs), list(configs)
        cfg0 = configs[0]
        self.k = k = len(configs)
        self.n_obs, self.n_actions = venvs[0].observation_space.shape[0], int(venvs[0].action_space.n)
        self.total_timesteps = int(cfg0.total_steps)
        self.num_timesteps = 0
        self.stack = _Stack(k, self.n_obs, self.n_actions, tuple(cfg0.net_arch))
        self.flat = torch.zeros(self.stack.size, requires_grad=True)
        self.gens = []
        for j, cfg in enumerate(configs):  # initialised exactly as FastPPO initialises each alone
            torch.manual_seed(cfg.seed)
            self.gens.append(torch.Generator().manual_seed(cfg.seed))
            self.stack.load(self.flat, j, build_actor_critic(self.n_obs, self.n_actions, tuple(cfg.net_arch),
                                                             cfg.activation))
        self.exp_avg = torch.zeros(self.stack.size)
        self.exp_avg_sq = torch.zeros(self.stack.size)
        self.adam_steps = torch.zeros(self.stack.size)  # per element: its policy's actor or critic step count
        self.relu = cfg0.activation == "relu"

        def col(name: str) -> torch.Tensor:
            return torch.tensor([float(getattr(c, name)) for c in configs], dtype=torch.float32)

        self.clip, self.vf_coef, self.max_grad_norm = col("clip_range")[:, None], col("vf_coef"), col("max_grad_norm")
        self.ent_coef = col("ent_coef")
        self.learn_actor = torch.ones(k, dtype=torch.bool)
        n, t = cfg0.n_envs, cfg0.n_steps
        self.gamma = np.repeat(np.asarray([c.gamma for c in configs], np.float32), n)
        self.lam = np.repeat(np.asarray([c.gae_lambda for c in configs], np.float32), n)
        self.obs = np.empty((k, t, n, self.n_obs), np.float32)  # policy-major: each policy's rollout is contiguous
        self.actions = np.empty((t, k, n), np.int64)
        self.logp = np.empty((t, k, n), np.float32)
        self.values = np.empty((t, k, n), np.float32)
        self.rewards = np.empty((t, k, n), np.float32)
        self.dones = np.empty((t, k, n), np.float32)
        self.cur = np.empty((k, n, self.n_obs), np.float32)
        self.last_obs = [venv.reset() for venv in self.venvs]

    # ---- the stacked network ----------------------------------------------------------------------

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``x`` (K, B, n_obs) -> logits (K, B, A), values (K, B)."""
        layers = self.stack.layers(self.flat)
        n_actor = len(self.stack.actor)

        def mlp(ls) -> torch.Tensor:
            h = x
            for j, (w, b) in enumerate(ls):
                h = torch.baddbmm(b, h, w)
                if j < len(ls) - 1:
                    h = torch.relu(h) if self.relu else torch.tanh(h)
            return h

        return mlp(layers[:n_actor]), mlp(layers[n_actor:]).squeeze(-1)

    def module(self, j: int):
        """Policy ``j`` as a FastPPO network (``build_actor_critic``)."""
        return self.stack.module(self.flat.detach(), j, self.configs[j], self.n_obs, self.n_actions)

    def load_module(self, j: int, model) -> None:
        self.stack.load(self.flat, j, model)

    # ---- rollout ----------------------------------------------------------------------------------

    def collect(self) -> None:
        """``n_steps`` steps of every game of every policy with the current policies."""
        t_len, k = self.configs[0].n_steps, self.k
        n = self.venvs[0].num_envs
        # each policy's Gumbel noise for the whole rollout: the numbers FastPPO draws one step at a time
        noise = torch.stack([torch.rand((t_len, n, self.n_actions), generator=g) for g in self.gens], dim=1)
        noise = torch.log(-torch.log(noise.clamp_(min=1e-20)))
        rows = np.arange(k)
        with torch.inference_mode(), single_blas_thread():
            for j in range(k):
                self.cur[j] = self.last_obs[j]
            for t in range(t_len):
                self.obs[:, t] = self.cur
                logits, values = self.forward(torch.from_numpy(self.cur))
                logp_all = torch.log_softmax(logits, dim=2)
                act = torch.argmax(logp_all - noise[t], dim=2)
                self.actions[t] = act.numpy()
                self.logp[t] = logp_all.gather(2, act[:, :, None]).squeeze(2).numpy()
                self.values[t] = values.numpy()
                for j, venv in enumerate(self.venvs):
                    venv.step_async(self.actions[t, j])
                    self.cur[j], self.rewards[t, j], self.dones[t, j], _ = venv.step_wait()
            self.last_values = self.forward(torch.from_numpy(self.cur))[1].numpy()
        self.last_obs = [self.cur[j].copy() for j in rows]
        self.num_timesteps += t_len * n

    # ---- update -----------------------------------------------------------------------------------

    def set_schedules(self, steps_before: int) -> None:
        """Entropy bonus and actor warm-up of every policy for the rollout after ``steps_before`` steps
        (as :func:`mesh.learn.fast_ppo.set_schedules`)."""
        for j, cfg in enumerate(self.configs):
            frac = min(1.0, steps_before / cfg.total_steps)
            self.ent_coef[j] = cfg.ent_coef + (cfg.ent_coef_final - cfg.ent_coef) * frac
            self.learn_actor[j] = steps_before >= cfg.actor_warmup_steps

    def update(self) -> None:
        """``n_epochs`` passes of minibatch PPO over the rollout just collected, all policies at once."""
        cfg0, k = self.configs[0], self.k
        remaining = 1.0 - self.num_timesteps / self.total_timesteps
        lr = torch.tensor([c.lr_final + (c.learning_rate - c.lr_final) * remaining for c in self.configs],
                          dtype=torch.float32)
        t_len, n = self.rewards.shape[0], self.rewards.shape[2]
        adv, ret = gae(self.rewards.reshape(t_len, k * n), self.values.reshape(t_len, k * n),
                       self.dones.reshape(t_len, k * n), self.last_values.reshape(k * n), self.gamma, self.lam)

        def per_policy(a: np.ndarray) -> torch.Tensor:  # (T, K, n) -> (K * T * n,), policy-major as self.obs
            return torch.from_numpy(np.ascontiguousarray(a.reshape(t_len, k, n).transpose(1, 0, 2)).reshape(-1))

        size = t_len * n
        obs = torch.from_numpy(self.obs.reshape(k * size, self.n_obs))
        acts, old_logp = per_policy(self.actions), per_policy(self.logp)
        adv_t, ret_t = per_policy(adv), per_policy(ret)
        owner = self.stack.owner
        trainable = ~self.stack.is_actor | self.learn_actor[owner]
        all_trainable = bool(self.learn_actor.all())
        offsets = (torch.arange(k) * size)[:, None]
        beta1, beta2 = BETAS
        lr_el = lr[owner]
        for _ in range(cfg0.n_epochs):
            perms = torch.stack([torch.randperm(size, generator=g) for g in self.gens]) + offsets
            for start in range(0, size, cfg0.batch_size):
                idx = perms[:, start:start + cfg0.batch_size].reshape(-1)
                b = idx.shape[0] // k
                logits, values = self.forward(obs.index_select(0, idx).view(k, b, self.n_obs))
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
                loss = (pg_loss - self.ent_coef * entropy.mean(dim=1) + self.vf_coef * v_loss).sum()
                self.flat.grad = None
                loss.backward()
                with torch.no_grad():
                    self._adam_step(self.flat.grad, lr_el, trainable, all_trainable, beta1, beta2)

    def _adam_step(self, grad: torch.Tensor, lr_el: torch.Tensor, trainable: torch.Tensor, all_trainable: bool,
                   beta1: float, beta2: float) -> None:
        """Per-policy gradient-norm clipping, then Adam on the trainable elements (torch's formula)."""
        owner = self.stack.owner
        if not all_trainable:
            grad = grad * trainable
        sq = torch.zeros(self.k).index_add_(0, owner, grad * grad)
        coef = torch.clamp(self.max_grad_norm / (sq.sqrt() + 1e-6), max=1.0)
        grad = grad * coef[owner]
        steps = self.adam_steps.add_(trainable) if not all_trainable else self.adam_steps.add_(1.0)
        m = torch.lerp(self.exp_avg, grad, 1 - beta1)
        v = self.exp_avg_sq * beta2 + (1 - beta2) * grad * grad
        bc1 = 1 - torch.pow(beta1, steps)
        bc2_sqrt = torch.sqrt(1 - torch.pow(beta2, steps))
        new = self.flat - (lr_el / bc1) * m / (v.sqrt() / bc2_sqrt + EPS)
        if all_trainable:
            self.exp_avg, self.exp_avg_sq = m, v
            self.flat.copy_(new)
        else:  # frozen actors keep their parameters and moments, as torch's Adam skips grad-less parameters
            self.exp_avg = torch.where(trainable, m, self.exp_avg)
            self.exp_avg_sq = torch.where(trainable, v, self.exp_avg_sq)
            self.flat.copy_(torch.where(trainable, new, self.flat))

    # ---- checkpoints ------------------------------------------------------------------------------

    def state_bytes(self, j: int) -> bytes:
        """Policy ``j``'s part of the state (parameters, Adam moments and steps, generator)."""
        sel = self.stack.owner == j
        buf = io.BytesIO()
        torch.save({"flat": self.flat.detach()[sel].clone(), "exp_avg": self.exp_avg[sel].clone(),
                    "exp_avg_sq": self.exp_avg_sq[sel].clone(), "adam_steps": self.adam_steps[sel].clone(),
                    "gen": self.gens[j].get_state(), "num_timesteps": self.num_timesteps}, buf)
        return buf.getvalue()

    def load_state(self, j: int, path: Path) -> None:
        doc = torch.load(path, weights_only=False)
        sel = self.stack.owner == j
        with torch.no_grad():
            self.flat[sel] = doc["flat"]
        self.exp_avg[sel], self.exp_avg_sq[sel], self.adam_steps[sel] = doc["exp_avg"], doc["exp_avg_sq"], doc["adam_steps"]
        self.gens[j].set_state(doc["gen"])
        self.num_timesteps = int(doc["num_timesteps"])


def _resume_point(jobs: Sequence[PolicyJob]) -> tuple[int, list[float]] | None:
    """(env steps, each policy's earlier wall seconds) when every job's folder holds a checkpoint of
    this loop with its config at the same step; else None (the batch starts afresh)."""
    steps, walls = set(), []
    for job in jobs:
        ckpt, meta_path = Path(job.workdir) / "checkpoint.pt", Path(job.workdir) / "checkpoint.json"
        if not (ckpt.exists() and meta_path.exists()):
            return None
        meta = json.loads(meta_path.read_text())
        if meta.get("config") != job.config.to_dict() or meta.get("loop") != "multi":
            return None
        steps.add(int(meta["env_steps"]))
        walls.append(float(meta["wall_s"]))
    return (steps.pop(), walls) if len(steps) == 1 else None


def save_checkpoints(trainer: MultiPPO, jobs: Sequence[PolicyJob], walls: Sequence[float]) -> None:
    """Each policy's ``checkpoint.pt`` and ``checkpoint.json`` (steps, wall, config) in its work folder."""
    for j, job in enumerate(jobs):
        atomic_write_bytes(Path(job.workdir) / "checkpoint.pt", trainer.state_bytes(j))
        meta = {"env_steps": int(trainer.num_timesteps), "wall_s": walls[j], "config": job.config.to_dict(),
                "loop": "multi", "together": trainer.k}
        atomic_write_text(Path(job.workdir) / "checkpoint.json", json.dumps(meta, indent=2) + "\n")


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
            trainer.load_state(j, Path(job.workdir) / "checkpoint.pt")
            venvs[j].env_steps = start_steps
            venvs[j].seed(job.config.seed + start_steps)
            _truncate_curve(curve, start_steps)
        else:
            curve.unlink(missing_ok=True)
            if job.config.init_actor == "bc":
                bc = job.init_policy if job.init_policy is not None else getattr(job.partner, "policy", None)
                if bc is None or not hasattr(bc, "mean"):
                    raise MeshError("init_actor 'bc' needs a BC policy to start from; the partner has none.")
                model = trainer.module(j)
                init_actor_from_bc(model, bc, venvs[j].obs_scale)
                trainer.load_module(j, model)
    if start_steps:
        trainer.last_obs = [venv.reset() for venv in venvs]
    t0 = time.perf_counter()
    states = [{"t0": t0, "wall0": walls0[j], "last_t": t0, "last_steps": start_steps, "last_eval": start_steps,
               "rows": []} for j in range(len(jobs))]
    records = [_recorder(venvs[j], job.config, Path(job.workdir),
                         None if progress is None else (lambda row, j=j: progress(j, row)),
                         states[j], job.layout, None, 1, lambda: None) for j, job in enumerate(jobs)]
    trainer.num_timesteps = start_steps
    cfg0 = configs[0]
    last_ckpt = start_steps
    while trainer.num_timesteps < cfg0.total_steps:
        trainer.set_schedules(trainer.num_timesteps)
        trainer.collect()
        trainer.update()
        for j, record in enumerate(records):
            record(trainer.num_timesteps, float(trainer.ent_coef[j]))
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
        out.append(PPOResult(export_policy(trainer.module(j), job.config, job.layout), curve, metrics))
    return out


def batches(items: Sequence[Any], together: int) -> list[list[Any]]:
    """``items`` in consecutive batches of at most ``together`` (1: one at a time)."""
    if together < 1:
        raise MeshError(f"--together must be at least 1, got {together}.")
    return [list(items[i:i + together]) for i in range(0, len(items), together)]


__all__ = ["PolicyJob", "MultiPPO", "SHARED", "check_batch", "train_many", "save_checkpoints", "batches"]
