"""PPO against fixed partners (PPO_BC, MESH's strategy policies): K policies x N games, one loop.

The algorithm is stable-baselines3's ``PPO("MlpPolicy")`` (separate actor and critic MLPs,
orthogonal initialisation, Adam with eps 1e-5, GAE, advantages normalised per minibatch, clipped
surrogate, unclipped value loss, gradient-norm clipping, learning rate and entropy bonus annealed
linearly), written out in plain torch over already-batched games; SB3 itself is only the test
oracle (``tests/learn/test_ppo_loop.py``: one update here equals SB3's on the same batch).

Every policy of a batch (:class:`PolicyJob`) has its own games (:class:`mesh.learn.games.TrainingGames`),
partner, reward, seed, network, Adam, random generator, schedules, actor warm-up and clipping;
what is shared is the work. In a rollout step the K actors and critics are one batched matmul per
layer over the K stacked networks; in an update each policy runs its own forward and backward pass
on its own minibatch while the losses of all K are one set of (K, batch) operations. So a policy's
result does not depend on its batch mates beyond float rounding; K = 1 is the plain case
(:func:`train_ppo`). The settings that shape the arrays (:data:`SHARED`) are equal within a batch.

Each policy writes its learning curve (``curve.csv``, :data:`CURVE_FIELDS`) and, every
``checkpoint_every`` env steps, ``checkpoint.pt`` (networks, optimiser, generator, steps) and
``checkpoint.json`` (steps, wall seconds, config) into its work folder; a rerun with the same
config resumes from the checkpoint's own steps. The trained actor is exported as plain tensors
(:func:`export_policy`, read by :class:`mesh.policies.ppo.PPOPolicy`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from mesh.env.agent import Agent
from mesh.env.layout import load_layout
from mesh.errors import MeshError
from mesh.learn.games import TrainingGames, observation_scale
from mesh.learn.shaping import RewardConfig, TrainingReward
from mesh.paths import atomic_write_bytes, atomic_write_text
from mesh.threads import single_blas_thread

ACTIVATIONS = ("relu", "tanh")
INIT_ACTORS = ("", "bc")
CURVE_FIELDS = ("env_steps", "wall_s", "soups_mean", "soups_p0", "soups_p1", "sparse_mean", "return_mean",
                "shaping_factor", "ent_coef", "steps_per_s", "eval_p0", "eval_p1")
# the settings that give the arrays their shapes or the loop its length: equal within a batch
SHARED = ("n_envs", "n_steps", "n_epochs", "batch_size", "net_arch", "activation", "horizon", "total_steps",
          "checkpoint_every", "threads")


@dataclass
class PPOConfig:
    """Every PPO hyperparameter (saved beside the trained policy)."""

    total_steps: int = 6_000_000
    n_envs: int = 128
    n_steps: int = 400  # steps per env per rollout (one 400-step episode)
    n_epochs: int = 4
    batch_size: int = 2048  # minibatch size (small: many updates per sample)
    learning_rate: float = 6e-4
    lr_final: float = 2e-4  # learning rate annealed linearly to this
    gamma: float = 0.99
    gae_lambda: float = 0.98
    clip_range: float = 0.2
    ent_coef: float = 0.03  # entropy bonus at the start ...
    ent_coef_final: float = 0.003  # ... annealed linearly to this
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: tuple[int, ...] = (64, 64)
    activation: str = "relu"
    horizon: int = 400
    threads: int = 1  # torch threads (1 is fastest for these small nets on few cores)
    # the update computes the critic's half in a second thread beside the actor's: the same numbers, bit
    # for bit (disjoint networks, each single-threaded), faster where a second core is free; not keyed
    critic_thread: bool = True
    checkpoint_every: int = 1_000_000  # env steps between checkpoints
    seed: int = 0
    init_actor: str = ""  # "" random actor; "bc": start from the training partner's BC network
    actor_warmup_steps: int = 0  # env steps at the start in which only the critic learns (BC start)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        if isinstance(self.reward, dict):
            self.reward = RewardConfig(**self.reward)
        self.net_arch = tuple(int(h) for h in self.net_arch)

    def validate(self) -> None:
        """Raise :class:`MeshError` on a config that cannot train (checked before any training)."""
        for name in ("total_steps", "n_envs", "n_steps", "n_epochs", "batch_size", "horizon", "threads",
                     "checkpoint_every"):
            if int(getattr(self, name)) < 1:
                raise MeshError(f"PPO setting {name} must be at least 1, got {getattr(self, name)}.")
        if self.activation not in ACTIVATIONS:
            raise MeshError(f"unknown activation {self.activation!r}; choose relu or tanh.")
        if not self.net_arch:
            raise MeshError("the PPO network needs at least one hidden layer.")
        if self.init_actor not in INIT_ACTORS:
            raise MeshError(f"unknown init_actor {self.init_actor!r}; choose '' (random) or 'bc'.")
        if self.init_actor and self.activation != "relu":
            raise MeshError("a BC-initialised actor needs activation relu (the BC networks are ReLU).")
        if self.actor_warmup_steps < 0:
            raise MeshError("PPO setting actor_warmup_steps must be at least 0.")
        if self.batch_size > self.n_envs * self.n_steps:
            raise MeshError(f"PPO batch_size {self.batch_size} exceeds the rollout size "
                            f"{self.n_envs * self.n_steps} (n_envs x n_steps).")
        for name in ("learning_rate", "lr_final"):
            if not getattr(self, name) > 0:
                raise MeshError(f"PPO setting {name} must be positive.")
        if not (self.clip_range > 0 and 0 < self.gamma <= 1 and 0 <= self.gae_lambda <= 1):
            raise MeshError("PPO clip_range must be positive and gamma, gae_lambda within [0, 1].")
        self.reward.validate()

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        d["reward"] = self.reward.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PPOConfig:
        """A config from :meth:`to_dict`'s form; an older config's ``loop`` (which of four
        implementations of this algorithm trained it) is dropped."""
        return cls(**{k: v for k, v in d.items() if k != "loop"})


@dataclass
class PPOResult:
    """What :func:`train_ppo` returns for a policy: the exported policy, its curve and summary metrics."""

    payload: dict[str, Any]
    curve: list[dict[str, float]]
    metrics: dict[str, Any]


@dataclass
class PolicyJob:
    """One policy of a batch: what :func:`train_ppo` takes for it."""

    layout: str
    partner: Agent
    config: PPOConfig
    workdir: Path
    init_policy: Any = None  # the BC network an ``init_actor="bc"`` actor starts from (default: the partner's)
    memory: Any = None  # an EventWindow (mesh.learn.history): the policy also sees a window of past events
    seat: int | None = None  # the chef the policy always plays (default: drawn per game, or the one blind to hidden orders)


# ---- the network ------------------------------------------------------------------------------------

class ActorCritic(nn.Module):
    """SB3's ``MlpPolicy`` networks (``net_arch`` {pi: arch, vf: arch}), initialised as SB3 does:
    orthogonal, gain sqrt 2 in hidden layers, 0.01 action head, 1 value head.
    ``forward(obs) -> (logits (B, A), values (B,))``."""

    def __init__(self, n_obs: int, n_actions: int, arch: tuple[int, ...], activation: str):
        super().__init__()
        act = nn.ReLU if activation == "relu" else nn.Tanh

        def mlp() -> nn.Sequential:
            sizes = (n_obs, *arch)
            return nn.Sequential(*[m for a, b in zip(sizes, sizes[1:], strict=False) for m in (nn.Linear(a, b), act())])

        self.pi, self.vf = mlp(), mlp()
        self.action_head = nn.Linear(arch[-1], n_actions)
        self.value_head = nn.Linear(arch[-1], 1)
        for module, gain in ((self.pi, math.sqrt(2)), (self.vf, math.sqrt(2)), (self.action_head, 0.01),
                             (self.value_head, 1.0)):
            for m in module.modules():
                if isinstance(m, nn.Linear):
                    nn.init.orthogonal_(m.weight, gain=gain)
                    m.bias.data.fill_(0.0)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.logits(obs), self.value(obs)

    def logits(self, obs: torch.Tensor) -> torch.Tensor:
        """The actor's action logits (B, A)."""
        return self.action_head(self.pi(obs))

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """The critic's values (B,)."""
        return self.value_head(self.vf(obs)).squeeze(-1)

    def actor_linears(self) -> list[nn.Linear]:
        return [m for m in self.pi if isinstance(m, nn.Linear)] + [self.action_head]

    def critic_linears(self) -> list[nn.Linear]:
        return [m for m in self.vf if isinstance(m, nn.Linear)] + [self.value_head]


def gae(rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, last_values: np.ndarray, gamma, lam
        ) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and returns (T, N) by generalised advantage estimation, as SB3's rollout buffer
    computes them; ``dones[t]`` marks that the episode ended after step t (no bootstrap across it);
    ``gamma`` and ``lam`` are numbers or one per column."""
    adv = np.zeros_like(rewards, dtype=np.float32)
    last = np.zeros(rewards.shape[1], np.float32)
    for t in range(rewards.shape[0] - 1, -1, -1):
        nxt = last_values if t == rewards.shape[0] - 1 else values[t + 1]
        live = 1.0 - dones[t]
        last = rewards[t] + gamma * nxt * live - values[t] + gamma * lam * live * last
        adv[t] = last
    return adv, adv + values


# ---- one policy's state -----------------------------------------------------------------------------

class Learner:
    """One policy: its games, network, Adam, random generator, schedules and step count."""

    def __init__(self, games: TrainingGames, config: PPOConfig):
        self.games, self.config = games, config
        torch.manual_seed(config.seed)
        self.gen = torch.Generator().manual_seed(config.seed)
        self.model = ActorCritic(games.n_obs, games.n_actions, tuple(config.net_arch), config.activation)
        self.opt = torch.optim.Adam(self.model.parameters(), lr=config.learning_rate, eps=1e-5, fused=True)
        self.ent_coef = config.ent_coef
        self.num_timesteps = 0
        self.last_obs = games.reset()
        self.last_values = np.zeros(games.num_envs, np.float32)

    def set_schedules(self) -> None:
        """The entropy bonus and actor warm-up of the rollout about to start, the learning rate of
        the update after it (SB3's progress: the steps including that rollout)."""
        cfg, steps = self.config, self.num_timesteps
        self.ent_coef = cfg.ent_coef + (cfg.ent_coef_final - cfg.ent_coef) * min(1.0, steps / cfg.total_steps)
        for lin in self.model.actor_linears():
            lin.requires_grad_(steps >= cfg.actor_warmup_steps)
        remaining = 1.0 - (steps + cfg.n_steps * cfg.n_envs) / cfg.total_steps
        for group in self.opt.param_groups:
            group["lr"] = cfg.lr_final + (cfg.learning_rate - cfg.lr_final) * remaining

    def state_bytes(self) -> bytes:
        buf = io.BytesIO()
        torch.save({"model": self.model.state_dict(), "opt": self.opt.state_dict(), "gen": self.gen.get_state(),
                    "num_timesteps": self.num_timesteps}, buf)
        return buf.getvalue()

    def load_state(self, doc: dict) -> None:
        self.model.load_state_dict(doc["model"])
        self.opt.load_state_dict(doc["opt"])
        self.gen.set_state(doc["gen"])
        self.num_timesteps = int(doc["num_timesteps"])


# ---- the batch: rollout and update ------------------------------------------------------------------

class PPOBatch:
    """K :class:`Learner` s whose rollouts and minibatch losses are computed together."""

    def __init__(self, learners: Sequence[Learner]):
        self.learners = list(learners)
        k, cfg = len(self.learners), self.learners[0].config
        t, n, f = cfg.n_steps, cfg.n_envs, self.learners[0].games.n_obs
        self.obs = np.empty((k, t, n, f), np.float32)  # policy-major: each policy's rollout is contiguous
        self.actions = np.empty((k, t, n), np.int64)
        self.logp, self.values, self.rewards, self.dones = (np.empty((k, t, n), np.float32) for _ in range(4))
        self.relu = cfg.activation == "relu"

    @property
    def num_timesteps(self) -> int:
        return self.learners[0].num_timesteps

    def _stacked(self, linears: Callable[[ActorCritic], list[nn.Linear]]) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Every layer of the K networks as (K, in, out) weights and (K, 1, out) biases."""
        per = [linears(ln.model) for ln in self.learners]
        return [(torch.stack([ls[i].weight for ls in per]).transpose(1, 2).contiguous(),
                 torch.stack([ls[i].bias for ls in per])[:, None, :]) for i in range(len(per[0]))]

    def _forward(self, layers: list, x: torch.Tensor) -> torch.Tensor:
        for j, (w, b) in enumerate(layers):
            x = torch.baddbmm(b, x, w)
            if j < len(layers) - 1:
                x = torch.relu(x) if self.relu else torch.tanh(x)
        return x

    def collect(self) -> None:
        """``n_steps`` steps of every game of every policy: one batched forward pass and sample per step."""
        _, t_len, n = self.actions.shape
        a = self.learners[0].games.n_actions
        with torch.inference_mode(), single_blas_thread():
            actor, critic = self._stacked(ActorCritic.actor_linears), self._stacked(ActorCritic.critic_linears)
            # each policy's Gumbel-max noise for the whole rollout, from its own generator
            u = torch.stack([torch.rand((t_len, n, a), generator=ln.gen) for ln in self.learners], dim=1)
            noise = torch.log(-torch.log(u.clamp_(min=1e-20)))
            cur = np.stack([ln.last_obs for ln in self.learners]).astype(np.float32)
            for t in range(t_len):
                self.obs[:, t] = cur
                x = torch.from_numpy(cur)
                logp_all = torch.log_softmax(self._forward(actor, x), dim=2)
                act = torch.argmax(logp_all - noise[t], dim=2)
                self.actions[:, t] = act.numpy()
                self.logp[:, t] = logp_all.gather(2, act[:, :, None]).squeeze(2).numpy()
                self.values[:, t] = self._forward(critic, x).squeeze(2).numpy()
                for j, ln in enumerate(self.learners):
                    cur[j], self.rewards[j, t], self.dones[j, t] = ln.games.step(self.actions[j, t])
            last_values = self._forward(critic, torch.from_numpy(cur)).squeeze(2).numpy()
        for j, ln in enumerate(self.learners):
            ln.last_obs, ln.last_values = cur[j].copy(), last_values[j].copy()
            ln.num_timesteps += t_len * n

    def update(self) -> None:
        """``n_epochs`` passes of minibatch PPO over the rollouts just collected; each policy's own
        minibatches, forward and backward pass, gradient clipping and Adam step."""
        learners, (k, t_len, n) = self.learners, self.actions.shape
        cfg0 = learners[0].config

        def time_major(x: np.ndarray) -> np.ndarray:  # (K, T, n) -> (T, K * n)
            return np.ascontiguousarray(x.transpose(1, 0, 2)).reshape(t_len, k * n)

        per_column = [np.repeat(np.asarray([getattr(ln.config, name) for ln in learners], np.float32), n)
                      for name in ("gamma", "gae_lambda")]
        adv, ret = gae(time_major(self.rewards), time_major(self.values), time_major(self.dones),
                       np.concatenate([ln.last_values for ln in learners]), *per_column)
        adv_t, ret_t = (torch.from_numpy(np.ascontiguousarray(x.reshape(t_len, k, n).transpose(1, 0, 2)).reshape(-1))
                        for x in (adv, ret))
        size = t_len * n
        obs = torch.from_numpy(self.obs.reshape(k * size, -1))
        acts, old_logp = torch.from_numpy(self.actions.reshape(-1)), torch.from_numpy(self.logp.reshape(-1))
        clip = torch.tensor([ln.config.clip_range for ln in learners], dtype=torch.float32)[:, None]
        vf_coef = torch.tensor([ln.config.vf_coef for ln in learners], dtype=torch.float32)
        ent_coef = torch.tensor([ln.ent_coef for ln in learners], dtype=torch.float32)
        params = [[p for p in ln.model.parameters() if p.requires_grad] for ln in learners]
        offsets = (torch.arange(k) * size)[:, None]

        def actor_half(x: torch.Tensor, idx: torch.Tensor, b: int) -> None:
            """The clipped surrogate and entropy terms of every policy, and their gradients."""
            logp_all = torch.log_softmax(torch.stack([ln.model.logits(x[j]) for j, ln in enumerate(learners)]), dim=2)
            logp = logp_all.gather(2, acts.index_select(0, idx).view(k, b, 1)).squeeze(2)
            entropy = -(logp_all.exp() * logp_all).sum(dim=2)
            a = adv_t.index_select(0, idx).view(k, b)
            if b > 1:
                a = (a - a.mean(dim=1, keepdim=True)) / (a.std(dim=1, keepdim=True) + 1e-8)
            ratio = torch.exp(logp - old_logp.index_select(0, idx).view(k, b))
            pg_loss = -torch.min(a * ratio, a * torch.clamp(ratio, 1 - clip, 1 + clip)).mean(dim=1)
            # the sum's gradient in policy j's parameters is the gradient of j's own loss
            loss = (pg_loss - ent_coef * entropy.mean(dim=1)).sum()
            if loss.requires_grad:  # not while every actor of the batch is in its warm-up
                loss.backward()

        def critic_half(x: torch.Tensor, idx: torch.Tensor, b: int) -> None:
            """The value loss of every policy, and its gradients (the critic's parameters only)."""
            values = torch.stack([ln.model.value(x[j]) for j, ln in enumerate(learners)])
            v_loss = (ret_t.index_select(0, idx).view(k, b) - values).pow(2).mean(dim=1)
            (vf_coef * v_loss).sum().backward()

        # The actor's and the critic's networks share no parameter, so their halves of the loss (whose sum
        # is PPO's loss) can be differentiated apart: in this thread and, with critic_thread, in a helper
        # thread at the same time (torch releases the GIL in its kernels); each half runs the same
        # single-threaded operations either way, so the gradients are the same to the bit.
        helper = ThreadPoolExecutor(max_workers=1) if cfg0.critic_thread else None
        try:
            for _ in range(cfg0.n_epochs):
                perms = torch.stack([torch.randperm(size, generator=ln.gen) for ln in learners]) + offsets
                for start in range(0, size, cfg0.batch_size):
                    idx = perms[:, start:start + cfg0.batch_size].reshape(-1)  # index_select: faster than obs[idx]
                    b = idx.shape[0] // k
                    x = obs.index_select(0, idx).view(k, b, -1)
                    for ln in learners:
                        ln.opt.zero_grad(set_to_none=True)
                    if helper is None:
                        actor_half(x, idx, b)
                        critic_half(x, idx, b)
                    else:
                        critic = helper.submit(critic_half, x, idx, b)
                        actor_half(x, idx, b)
                        critic.result()
                    for ln, ps in zip(learners, params, strict=True):
                        torch.nn.utils.clip_grad_norm_(ps, ln.config.max_grad_norm)
                        ln.opt.step()
        finally:
            if helper is not None:
                helper.shutdown()


# ---- training ---------------------------------------------------------------------------------------

def train_ppo(layout: str, partner: Agent, config: PPOConfig, workdir: Path,
              progress: Callable[[dict], None] | None = None,
              evaluate: Callable[[dict], tuple[float, float]] | None = None, eval_every: int = 500_000,
              init_policy=None, memory=None, seat: int | None = None) -> PPOResult:
    """Train one policy on ``layout`` with the fixed ``partner``; resume from ``workdir``'s checkpoint if any.

    With ``config.init_actor == "bc"`` the actor starts as ``init_policy`` (a
    :class:`mesh.policies.bc.BCPolicy`, by default the partner's own network) and, for the first
    ``config.actor_warmup_steps`` steps, only the critic learns. ``evaluate(payload) -> (reward
    position 0, reward position 1)``, when given, runs every ``eval_every`` env steps into the curve
    (``eval_p0``, ``eval_p1``); its time counts in ``wall_s``. ``memory``: an
    :class:`mesh.learn.history.EventWindow` the policy also sees; ``seat``: the learner's chef in every
    game (default: either, by the games' draw).
    """
    job = PolicyJob(layout, partner, config, Path(workdir), init_policy, memory, seat=seat)
    report = None if progress is None else (lambda _j, row: progress(row))
    return _train([job], report, evaluate, eval_every)[0]


def train_many(jobs: Sequence[PolicyJob], progress: Callable[[int, dict], None] | None = None) -> list[PPOResult]:
    """Train every job's policy together (``progress(j, row)`` per curve row); resume when every
    folder holds a checkpoint at the same step. Returns each policy's :class:`PPOResult`
    (``train_wall_s`` is the batch's wall time, shared)."""
    return _train(list(jobs), progress, None, 1)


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


def batches(items: Sequence[Any], together: int) -> list[list[Any]]:
    """``items`` in consecutive batches of at most ``together`` (1: one at a time)."""
    if together < 1:
        raise MeshError(f"--together must be at least 1, got {together}.")
    return [list(items[i:i + together]) for i in range(0, len(items), together)]


def _train(jobs: list[PolicyJob], progress, evaluate, eval_every: int) -> list[PPOResult]:
    jobs = [replace(job, workdir=Path(job.workdir)) for job in jobs]
    configs = [job.config for job in jobs]
    check_batch(configs)
    torch.set_num_threads(configs[0].threads)
    learners = [Learner(TrainingGames(job.layout, job.partner, TrainingReward(job.config.reward),
                                      n_envs=job.config.n_envs, horizon=job.config.horizon, seed=job.config.seed,
                                      memory=job.memory, seat=job.seat),
                        job.config) for job in jobs]
    start_steps, walls0 = _resume(jobs, learners)
    for job, ln in zip(jobs, learners, strict=True):
        if not start_steps and job.config.init_actor == "bc":
            bc = job.init_policy if job.init_policy is not None else getattr(job.partner, "policy", None)
            if bc is None or not hasattr(bc, "mean"):
                raise MeshError("init_actor 'bc' needs a BC policy to start from; the partner has none.")
            init_actor_from_bc(ln.model, bc, ln.games.obs_scale)
    batch = PPOBatch(learners)
    t0 = time.perf_counter()
    curves = [_Curve(job, start_steps, wall0, t0, None if progress is None else (lambda row, j=j: progress(j, row)),
                     evaluate, eval_every) for j, (job, wall0) in enumerate(zip(jobs, walls0, strict=True))]
    cfg0, last_ckpt = configs[0], start_steps
    while batch.num_timesteps < cfg0.total_steps:
        for ln in learners:
            ln.set_schedules()
        batch.collect()
        batch.update()
        for curve, ln in zip(curves, learners, strict=True):
            curve.record(ln)
        if batch.num_timesteps - last_ckpt >= cfg0.checkpoint_every:
            for job, ln, curve in zip(jobs, learners, curves, strict=True):
                _save_checkpoint(ln, job, curve.wall_s())
            last_ckpt = batch.num_timesteps
    out = []
    for job, ln, curve in zip(jobs, learners, curves, strict=True):
        rows = read_curve(job.workdir / "curve.csv")
        tail = rows[-max(1, len(rows) // 10):] if rows else []
        wall_s, steps = curve.wall_s(), ln.num_timesteps
        metrics = {"env_steps": steps, "train_wall_s": round(wall_s, 1),
                   "env_steps_per_s": round(steps / wall_s, 1) if wall_s > 0 else None,
                   "resumed_from": start_steps, "together": len(jobs),
                   **{f"final_{k}": _mean([r.get(k, math.nan) for r in tail])
                      for k in ("soups_mean", "soups_p0", "soups_p1")}}
        out.append(PPOResult(export_policy(ln.model, job.config, job.layout, ln.games.obs_scale), rows, metrics))
    return out


class _Curve:
    """A policy's learning-curve rows (``curve.csv``) after each rollout, its ``evaluate`` checks and progress."""

    def __init__(self, job: PolicyJob, start_steps: int, wall0: float, t0: float, progress, evaluate, eval_every):
        self.job, self.wall0, self.t0, self.progress = job, wall0, t0, progress
        self.evaluate, self.eval_every = evaluate, eval_every
        self.last_t, self.last_steps, self.last_eval = t0, start_steps, start_steps

    def wall_s(self) -> float:
        return self.wall0 + (time.perf_counter() - self.t0)

    def record(self, ln: Learner) -> None:
        log = ln.games.episode_log
        if not log:
            return
        row = dict(log[-1])
        log.clear()
        now = time.perf_counter()
        row.update(wall_s=self.wall_s(), env_steps=int(ln.num_timesteps), ent_coef=float(ln.ent_coef),
                   steps_per_s=(ln.num_timesteps - self.last_steps) / (now - self.last_t))
        if self.evaluate is not None and row["env_steps"] - self.last_eval >= self.eval_every:
            row["eval_p0"], row["eval_p1"] = self.evaluate(export_policy(ln.model, self.job.config, self.job.layout))
            self.last_eval = row["env_steps"]
        self.last_t, self.last_steps = time.perf_counter(), row["env_steps"]
        _append_curve(self.job.workdir / "curve.csv", row)
        if self.progress is not None:
            self.progress(row)


# ---- checkpoints and curves -------------------------------------------------------------------------

def _resume(jobs: list[PolicyJob], learners: list[Learner]) -> tuple[int, list[float]]:
    """Load every job's checkpoint when all hold one of their config at the same step (that of
    ``checkpoint.pt`` itself: a kill between its write and ``checkpoint.json``'s leaves the .json
    behind); returns (the steps resumed from, each policy's earlier wall seconds). Otherwise the
    batch starts afresh, its old curves removed."""
    for job in jobs:
        job.workdir.mkdir(parents=True, exist_ok=True)
    states, walls = [], []
    for job in jobs:
        ckpt, meta_path = job.workdir / "checkpoint.pt", job.workdir / "checkpoint.json"
        meta = json.loads(meta_path.read_text()) if meta_path.exists() else None
        if not ckpt.exists() or meta is None or PPOConfig.from_dict(meta["config"]).to_dict() != job.config.to_dict():
            break
        states.append(torch.load(ckpt, weights_only=False))
        walls.append(float(meta["wall_s"]))
    steps = {int(s["num_timesteps"]) for s in states}
    if len(states) < len(jobs) or len(steps) != 1:
        for job in jobs:
            (job.workdir / "curve.csv").unlink(missing_ok=True)
        return 0, [0.0] * len(jobs)
    start = steps.pop()
    for job, ln, state in zip(jobs, learners, states, strict=True):
        ln.load_state(state)
        ln.games.env_steps = start
        ln.games.seed(job.config.seed + start)
        ln.last_obs = ln.games.reset()
        rows = [r for r in read_curve(job.workdir / "curve.csv") if r.get("env_steps", 0) <= start]
        (job.workdir / "curve.csv").unlink(missing_ok=True)
        for r in rows:
            _append_curve(job.workdir / "curve.csv", r)
    return start, walls


def _save_checkpoint(ln: Learner, job: PolicyJob, wall_s: float) -> None:
    atomic_write_bytes(job.workdir / "checkpoint.pt", ln.state_bytes())
    meta = {"env_steps": int(ln.num_timesteps), "wall_s": wall_s, "config": job.config.to_dict()}
    atomic_write_text(job.workdir / "checkpoint.json", json.dumps(meta, indent=2) + "\n")


def _append_curve(path: Path, row: dict[str, float]) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CURVE_FIELDS, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerow(row)


def read_curve(path: Path) -> list[dict[str, float]]:
    """Rows of a ``curve.csv`` as floats."""
    if not Path(path).exists():
        return []
    with open(path, newline="") as fh:
        return [{k: float(v) for k, v in r.items() if v not in ("", None)} for r in csv.DictReader(fh)]


def _mean(xs: list[float]) -> float | None:
    xs = [x for x in xs if x == x]
    return float(np.mean(xs)) if xs else None


# ---- BC start and the exported policy ---------------------------------------------------------------

def init_actor_from_bc(model: ActorCritic, bc, obs_scale: np.ndarray) -> None:
    """Copy a BC network into the actor, so that PPO starts from the human model's policy.

    The BC net reads ``(x - mean) / std``, the PPO actor ``x * obs_scale``; the first layer is
    rewritten so that both compute the same logits: ``W' = W / (std * scale)``, ``b' = b - W (mean / std)``.
    """
    lins = model.actor_linears()
    shapes = [tuple(lin.weight.shape) for lin in lins]
    if shapes != [tuple(w.shape) for w in bc.weights]:
        raise MeshError(f"the BC network's layers {[tuple(w.shape) for w in bc.weights]} do not match the PPO "
                        f"actor's {shapes}; set net_arch to the BC hidden sizes.")
    w0 = np.asarray(bc.weights[0], np.float64)
    mean, std = np.asarray(bc.mean, np.float64), np.asarray(bc.std, np.float64)
    first_w = w0 / (std * np.asarray(obs_scale, np.float64))[None, :]
    first_b = np.asarray(bc.biases[0], np.float64) - w0 @ (mean / std)
    with torch.no_grad():
        for lin, w, b in zip(lins, [first_w, *bc.weights[1:]], [first_b, *bc.biases[1:]], strict=True):
            lin.weight.copy_(torch.as_tensor(np.asarray(w), dtype=lin.weight.dtype))
            lin.bias.copy_(torch.as_tensor(np.asarray(b), dtype=lin.bias.dtype))


def export_policy(model: ActorCritic, config: PPOConfig, layout: str, obs_scale: np.ndarray | None = None) -> dict[str, Any]:
    """The actor of a trained network as plain tensors: hidden Linear layers then the action head
    (``obs_scale``: the games' feature scale, by default the layout's 96)."""
    lins = model.actor_linears()
    scale = observation_scale(load_layout(layout)) if obs_scale is None else obs_scale
    scale = torch.from_numpy(np.ascontiguousarray(scale))
    return {"format": "mesh-ppo-1", "layout": layout, "activation": config.activation, "obs_scale": scale,
            "weights": [lin.weight.detach().cpu().clone() for lin in lins],
            "biases": [lin.bias.detach().cpu().clone() for lin in lins],
            "config": json.dumps(config.to_dict())}


__all__ = ["PPOConfig", "PPOResult", "PolicyJob", "ActorCritic", "Learner", "PPOBatch", "SHARED", "CURVE_FIELDS",
           "train_ppo", "train_many", "check_batch", "batches", "gae", "init_actor_from_bc", "export_policy",
           "read_curve"]
