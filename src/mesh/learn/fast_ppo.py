"""The ``fast`` PPO loop: stable-baselines3's PPO algorithm without its per-step machinery.

Same algorithm and hyperparameters as ``PPO("MlpPolicy")`` of SB3 (separate actor and critic MLPs,
orthogonal initialisation, Adam with eps 1e-5, GAE, advantages normalised per minibatch, clipped
surrogate, unclipped value loss, gradient-norm clipping, the learning rate set once per update
from the progress), written out in plain torch so that a rollout step is one batched forward pass
and one batched sample instead of SB3's distribution objects, per-step tensor conversions and
buffer bookkeeping, and the update touches one flat buffer. It is hand-written because no library
exposes PPO over an already-batched environment without those per-step costs; SB3 remains the
``sb3`` loop (:func:`mesh.learn.ppo.train_ppo` picks by ``PPOConfig.loop``).

The rollout runs on :class:`mesh.learn.vecenv.OvercookedVecEnv` (one engine call, one partner
call per step for all games); curve rows, checkpoints and resume behave as in the SB3 loop (the
checkpoint is ``checkpoint.pt``: networks, optimiser and random states).
"""

from __future__ import annotations

import io
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import nn

from mesh.learn.actor import actor_parameters
from mesh.paths import atomic_write_bytes, atomic_write_text
from mesh.threads import single_blas_thread


def build_actor_critic(n_obs: int, n_actions: int, arch: tuple[int, ...], activation: str):
    """The actor and critic networks of SB3's ``MlpPolicy`` (``net_arch`` {pi: arch, vf: arch}),
    initialised as SB3 does (orthogonal, gain sqrt 2 in hidden layers, 0.01 action head, 1 value head)."""
    act = nn.ReLU if activation == "relu" else nn.Tanh

    def mlp() -> nn.Sequential:
        layers: list[nn.Module] = []
        last = n_obs
        for h in arch:
            layers += [nn.Linear(last, h), act()]
            last = h
        return nn.Sequential(*layers)

    class ActorCritic(nn.Module):
        """``forward(obs) -> (logits (B, A), values (B,))``."""

        def __init__(self) -> None:
            super().__init__()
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
            return self.action_head(self.pi(obs)), self.value_head(self.vf(obs)).squeeze(-1)

        def actor_linears(self) -> list[nn.Linear]:
            return [m for m in self.pi if isinstance(m, nn.Linear)] + [self.action_head]

    return ActorCritic()


def gae(rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, last_values: np.ndarray, gamma: float,
        lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and returns (T, N) by generalised advantage estimation; ``dones[t]`` marks that
    the episode ended after step t (no bootstrap across it), as SB3's rollout buffer computes them."""
    steps = rewards.shape[0]
    adv = np.zeros_like(rewards, dtype=np.float32)
    last = np.zeros(rewards.shape[1], np.float32)
    for t in range(steps - 1, -1, -1):
        nxt = last_values if t == steps - 1 else values[t + 1]
        live = 1.0 - dones[t]
        delta = rewards[t] + gamma * nxt * live - values[t]
        last = delta + gamma * lam * live * last
        adv[t] = last
    return adv, adv + values


class FastPPO:
    """PPO state (networks, optimiser, schedules, random generator) and its rollout and update steps."""

    def __init__(self, venv, config, total_timesteps: int):
        self.venv, self.config = venv, config
        self.total_timesteps = int(total_timesteps)  # for the learning-rate schedule (SB3's total)
        self.num_timesteps = 0
        torch.manual_seed(config.seed)
        self.gen = torch.Generator().manual_seed(config.seed)
        self.model = build_actor_critic(venv.observation_space.shape[0], int(venv.action_space.n),
                                        tuple(config.net_arch), config.activation)
        self.opt = torch.optim.Adam(self.model.parameters(), lr=config.learning_rate, eps=1e-5, fused=True)
        self.ent_coef = config.ent_coef
        n, t, f = venv.num_envs, config.n_steps, venv.observation_space.shape[0]
        self.obs = np.empty((t, n, f), np.float32)
        self.actions = np.empty((t, n), np.int64)
        self.logp = np.empty((t, n), np.float32)
        self.values = np.empty((t, n), np.float32)
        self.rewards = np.empty((t, n), np.float32)
        self.dones = np.empty((t, n), np.float32)
        self.weights: np.ndarray | None = None  # per-sample weights of the surrogate (None: all 1)
        self.last_obs = venv.reset()

    # ---- rollout ----------------------------------------------------------------------------------

    def collect(self) -> None:
        """``n_steps`` steps of every game with the current policy into the buffers."""
        venv, model = self.venv, self.model
        with torch.inference_mode(), single_blas_thread():
            for t in range(self.config.n_steps):
                self.obs[t] = self.last_obs
                logits, values = model(torch.from_numpy(self.obs[t]))
                logp_all = torch.log_softmax(logits, dim=1)
                # Gumbel-max: one batched draw from the categorical distributions
                u = torch.rand(logp_all.shape, generator=self.gen).clamp_(min=1e-20)
                act = torch.argmax(logp_all - torch.log(-torch.log(u)), dim=1)
                self.actions[t] = act.numpy()
                self.logp[t] = logp_all.gather(1, act[:, None]).squeeze(1).numpy()
                self.values[t] = values.numpy()
                venv.step_async(self.actions[t])
                self.last_obs, rew, done, _ = venv.step_wait()
                self.rewards[t] = rew
                self.dones[t] = done
            self.last_values = model(torch.from_numpy(np.ascontiguousarray(self.last_obs)))[1].numpy()
        self.num_timesteps += self.config.n_steps * venv.num_envs

    # ---- update -----------------------------------------------------------------------------------

    def update(self) -> dict[str, float]:
        """``n_epochs`` passes of minibatch PPO over the rollout just collected."""
        cfg = self.config
        progress_remaining = 1.0 - self.num_timesteps / self.total_timesteps
        lr = cfg.lr_final + (cfg.learning_rate - cfg.lr_final) * progress_remaining
        for group in self.opt.param_groups:
            group["lr"] = lr
        adv, ret = gae(self.rewards, self.values, self.dones, self.last_values, cfg.gamma, cfg.gae_lambda)
        size = adv.size
        obs = torch.from_numpy(self.obs.reshape(size, -1))
        acts = torch.from_numpy(self.actions.reshape(size))
        old_logp = torch.from_numpy(self.logp.reshape(size))
        adv_t, ret_t = torch.from_numpy(adv.reshape(size)), torch.from_numpy(ret.reshape(size))
        weights = None if self.weights is None else torch.from_numpy(self.weights.reshape(size))
        params = [p for p in self.model.parameters() if p.requires_grad]
        clip = cfg.clip_range
        last = {}
        for _ in range(cfg.n_epochs):
            perm = torch.randperm(size, generator=self.gen)
            for start in range(0, size, cfg.batch_size):
                idx = perm[start:start + cfg.batch_size]  # index_select: several times faster than obs[idx]
                logits, values = self.model(obs.index_select(0, idx))
                logp_all = torch.log_softmax(logits, dim=1)
                logp = logp_all.gather(1, acts.index_select(0, idx)[:, None]).squeeze(1)
                entropy = -(logp_all.exp() * logp_all).sum(dim=1)
                a = adv_t.index_select(0, idx)
                if a.numel() > 1:
                    a = (a - a.mean()) / (a.std() + 1e-8)
                ratio = torch.exp(logp - old_logp.index_select(0, idx))
                surrogate = torch.min(a * ratio, a * torch.clamp(ratio, 1 - clip, 1 + clip))
                if weights is not None:
                    surrogate = surrogate * weights.index_select(0, idx)
                pg_loss = -surrogate.mean()
                v_loss = torch.nn.functional.mse_loss(ret_t.index_select(0, idx), values)
                loss = pg_loss - self.ent_coef * entropy.mean() + cfg.vf_coef * v_loss
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
                self.opt.step()
                last = {"pg_loss": pg_loss, "v_loss": v_loss, "entropy": entropy}
        return {k: float(v.detach().mean()) for k, v in last.items()}

    # ---- checkpoints ------------------------------------------------------------------------------

    def state_bytes(self) -> bytes:
        buf = io.BytesIO()
        torch.save({"model": self.model.state_dict(), "opt": self.opt.state_dict(), "gen": self.gen.get_state(),
                    "num_timesteps": self.num_timesteps}, buf)
        return buf.getvalue()

    def load_state(self, path: Path | dict) -> None:
        """The trainer's state from a checkpoint file, or from its contents already read."""
        doc = path if isinstance(path, dict) else torch.load(path, weights_only=False)
        self.model.load_state_dict(doc["model"])
        self.opt.load_state_dict(doc["opt"])
        self.gen.set_state(doc["gen"])
        self.num_timesteps = int(doc["num_timesteps"])


def start_or_resume(venv, config, workdir: Path, make: Callable[..., FastPPO] = FastPPO
                    ) -> tuple[FastPPO, int, float]:
    """A trainer ``make(venv, config, total_timesteps)`` for ``venv``, resumed from ``workdir``'s
    checkpoint when its config matches; returns (trainer, steps it resumed from, wall seconds of the
    earlier runs)."""
    ckpt, meta_path = workdir / "checkpoint.pt", workdir / "checkpoint.json"
    start_steps, wall0 = 0, 0.0
    trainer = make(venv, config, config.total_steps)
    if ckpt.exists() and meta_path.exists() and json.loads(meta_path.read_text())["config"] == config.to_dict():
        meta = json.loads(meta_path.read_text())
        trainer.load_state(ckpt)
        # the steps come from checkpoint.pt itself: a run killed between writing it and checkpoint.json
        # leaves the .json one checkpoint behind (the wall seconds are then that much short)
        start_steps, wall0 = int(trainer.num_timesteps), float(meta["wall_s"])
        venv.env_steps = start_steps
        venv.seed(config.seed + start_steps)
        trainer.last_obs = venv.reset()
    return trainer, start_steps, wall0


def run_fast(trainer: FastPPO, config, workdir: Path, record: Callable[[int, float], dict | None],
             wall_s: Callable[[], float]) -> None:
    """Alternate rollouts and updates until ``config.total_steps``; checkpoint every
    ``config.checkpoint_every`` steps (``wall_s()`` gives the training wall time so far)."""
    last_ckpt = trainer.num_timesteps
    while trainer.num_timesteps < config.total_steps:
        set_schedules(trainer, trainer.num_timesteps)
        trainer.collect()
        trainer.update()
        record(trainer.num_timesteps, trainer.ent_coef)
        if trainer.num_timesteps - last_ckpt >= config.checkpoint_every:
            save_checkpoint(trainer, workdir, config, wall_s())
            last_ckpt = trainer.num_timesteps


def set_schedules(trainer: FastPPO, steps_before: int) -> None:
    """The entropy bonus and the actor warm-up for the rollout that starts after ``steps_before``
    env steps (as the SB3 loop sets them at each rollout's start)."""
    config = trainer.config
    frac = min(1.0, steps_before / config.total_steps)
    trainer.ent_coef = config.ent_coef + (config.ent_coef_final - config.ent_coef) * frac
    learn_actor = steps_before >= config.actor_warmup_steps
    for param in actor_parameters(trainer.model):
        param.requires_grad_(learn_actor)


def save_checkpoint(trainer: FastPPO, workdir: Path, config, wall_s: float) -> None:
    """``checkpoint.pt`` (networks, optimiser, generator) and ``checkpoint.json`` (steps, wall, config)."""
    atomic_write_bytes(workdir / "checkpoint.pt", trainer.state_bytes())
    meta = {"env_steps": int(trainer.num_timesteps), "wall_s": wall_s, "config": config.to_dict()}
    atomic_write_text(workdir / "checkpoint.json", json.dumps(meta, indent=2) + "\n")


def timed_loop(trainer: FastPPO, rollouts: int) -> dict[str, float]:
    """Seconds spent in rollouts and in updates over ``rollouts`` iterations (for ``mesh bench train``)."""
    times = {"collect": 0.0, "train": 0.0}
    for _ in range(rollouts):
        t = time.perf_counter()
        trainer.collect()
        times["collect"] += time.perf_counter() - t
        t = time.perf_counter()
        trainer.update()
        times["train"] += time.perf_counter() - t
    return times


__all__ = ["FastPPO", "build_actor_critic", "gae", "start_or_resume", "run_fast", "set_schedules", "save_checkpoint", "timed_loop"]
