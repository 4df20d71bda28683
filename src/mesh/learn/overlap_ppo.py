"""The ``overlap`` PPO loop: rollouts in a second process while the learner updates (two cores).

The learner (this process) and one rollout worker (a spawned process that owns the VecEnv and the
training partner) work at the same time: while the learner runs the update on rollout i, the
worker collects rollout i+1 with the actor the learner sent before that update. Every rollout but
the first is so collected by a policy one update old (the behaviour policy), and the update corrects
for that lag as decoupled PPO does (Hilton et al. 2022, "Batch size-invariance for policy
optimization"): at the start of an update the learner evaluates its current policy (the proximal
policy) and critic on the rollout; the advantages come from GAE over the current critic's values;
the clipped ratio is taken against the proximal policy, and each sample is weighted by
``pi_prox / pi_behaviour`` (capped at :data:`MAX_WEIGHT`). With no lag (the first rollout) the
weights are 1 and the update is :class:`mesh.learn.fast_ppo.FastPPO`'s exactly.

The worker (forked where the platform can) runs the actor in NumPy and writes each rollout into
shared memory, one of two slots, so nothing large crosses the pipe; what does cross it is the
actor's weights (about 40 kB) one way and the finished episodes' rows the other.

Once its rollout is collected the worker would idle while the update goes on; instead it helps
(:mod:`mesh.learn.shared_update`): each minibatch's gradient has an actor part, which the learner
computes, and a critic part, which goes to the worker when it is free (reading the networks'
parameters, which live in shared memory) and else to the learner. Both compute it with the same
single-threaded code, so a run does not depend on who computed which part, and each minibatch's
step is :meth:`FastPPO.update`'s to the bit.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable
from multiprocessing.shared_memory import SharedMemory
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mesh.errors import MeshError
from mesh.learn import shared_update as su
from mesh.learn.actor import actor_parameters
from mesh.learn.fast_ppo import FastPPO, gae, save_checkpoint, set_schedules
from mesh.learn.vecenv import OvercookedVecEnv
from mesh.threads import single_blas_thread

MAX_WEIGHT = 2.0  # cap on pi_prox / pi_behaviour (it stays near 1 with a lag of one update)
# "auto": once the rollout is in, minibatches go the faster way (with the worker's help or the learner
# alone, by the mean wall seconds per minibatch of the last update that tried each); every
# HELP_PROBE_EVERY updates the first HELP_PROBE minibatches after the rollout try the other way
HELP_PROBE, HELP_PROBE_EVERY = 8, 4
HELPERS = ("auto", "never", "always")  # who computes minibatches' critic parts (see OverlapPPO)
_FIELDS = (("obs", np.float32, True), ("actions", np.int64, False), ("logp", np.float32, False),
           ("rewards", np.float32, False), ("dones", np.float32, False), ("last_obs", np.float32, None))


def _shapes(n_steps: int, n_envs: int, n_obs: int) -> dict[str, tuple[tuple[int, ...], Any]]:
    out = {}
    for name, dtype, has_obs in _FIELDS:
        if has_obs is None:
            out[name] = ((n_envs, n_obs), dtype)
        else:
            out[name] = ((n_steps, n_envs, n_obs) if has_obs else (n_steps, n_envs), dtype)
    return out


class _Slots:
    """Two rollout buffers in shared memory, viewed as NumPy arrays in both processes."""

    def __init__(self, shapes: dict, names: list[str] | None = None):
        self.shapes = shapes
        size = sum(int(np.prod(s)) * np.dtype(d).itemsize for s, d in shapes.values())
        self.mems = ([SharedMemory(name=n) for n in names] if names
                     else [SharedMemory(create=True, size=size) for _ in range(2)])
        self.views = []
        for mem in self.mems:
            arrays, off = {}, 0
            for key, (shape, dtype) in shapes.items():
                arrays[key] = np.ndarray(shape, dtype, buffer=mem.buf, offset=off)
                off += int(np.prod(shape)) * np.dtype(dtype).itemsize
            self.views.append(arrays)

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.mems]

    def close(self, unlink: bool) -> None:
        self.views = []
        for mem in self.mems:
            mem.close()
            if unlink:
                mem.unlink()


def _actor_forward(weights: list[np.ndarray], biases: list[np.ndarray], relu: bool, obs: np.ndarray) -> np.ndarray:
    h = obs
    for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
        h = h @ w + b
        if k < len(weights) - 1:
            h = np.maximum(h, 0.0, out=h) if relu else np.tanh(h, out=h)
    return h


def _worker(conn, slot_names: list[str], shapes: dict, venv_args: dict, seed: int, learner_end=None,
            share: su.UpdateShare | None = None, model=None, config=None) -> None:
    """The rollout process: on (slot, actor, env_steps) collect one rollout into that slot; between
    rollouts (forked, with ``share``), compute the critic parts of the learner's minibatches."""
    if learner_end is not None:  # forked: close the learner's end, so that its exit reaches us as EOF
        learner_end.close()
    slots = _Slots(shapes, slot_names)
    try:
        venv = OvercookedVecEnv(**venv_args)
        rng = np.random.default_rng(seed)
        obs = venv.reset()
        if share is not None:
            torch.set_num_threads(config.threads)  # the learner's setting: both compute critic parts alike
        while True:
            if share is not None and not conn.poll():
                # woken by each minibatch posted and each message; the timeout only rechecks the pipe
                share.posted.acquire(timeout=0.5)
                if not conn.poll():
                    su.help_once(share, model, slots.views, config)
                    continue
            try:
                msg = conn.recv()
            except EOFError:  # the learner is gone
                break
            if msg is None:
                break
            slot, (weights, biases, relu) = msg
            buf = slots.views[slot]
            with single_blas_thread():
                for t in range(buf["actions"].shape[0]):
                    buf["obs"][t] = obs
                    logits = _actor_forward(weights, biases, relu, obs)
                    logits -= logits.max(axis=1, keepdims=True)
                    logp_all = logits - np.log(np.exp(logits).sum(axis=1, keepdims=True))
                    act = np.argmax(logp_all - np.log(-np.log(rng.random(logp_all.shape) + 1e-20)), axis=1)
                    buf["actions"][t] = act
                    buf["logp"][t] = logp_all[np.arange(act.shape[0]), act]
                    venv.step_async(act)
                    obs, rew, done, _ = venv.step_wait()
                    buf["rewards"][t] = rew
                    buf["dones"][t] = done
            buf["last_obs"][:] = obs
            log = list(venv.episode_log)
            venv.episode_log.clear()
            conn.send((slot, log))
    except Exception as exc:  # the learner raises it: one sentence, not a hang
        conn.send((None, f"{type(exc).__name__}: {exc}"))
    finally:
        slots.close(unlink=False)
        conn.close()


class OverlapPPO(FastPPO):
    """FastPPO whose rollouts come from a worker process, one update behind the learner."""

    def __init__(self, venv, config, total_timesteps: int, helper: str = "auto"):
        """``helper``: "auto" (the default: the worker computes minibatches' critic parts when it is
        free and that was faster; 2.1-2.2x sb3 on a quiet 2-core machine against 1.6-1.7x without
        the help, and no slower at load 9: docs/benchmarks.md), "never" (the learner computes every
        critic part) or "always" (the learner waits for the worker to compute every critic part; for
        tests). All three give the same run, bit for bit."""
        if helper not in HELPERS:
            raise ValueError(f"helper must be one of {HELPERS}, got {helper!r}")
        super().__init__(venv, config, total_timesteps)
        n_obs = venv.observation_space.shape[0]
        self.slots = _Slots(_shapes(config.n_steps, venv.num_envs, n_obs))
        self.worker = None
        self.pending: int | None = None  # the slot the worker is filling
        self.next_slot = 0
        self.buf_slot = 0  # the slot the next update learns from
        self.critic_parts = [0, 0]  # critic parts computed by the learner, the worker (timing-dependent)
        self.help_walls: list[float | None] = [None, None]  # s per post-rollout minibatch: alone, helped
        self.updates = 0
        # fork where there is one: no re-import of the caller's script (spawn needs a __main__ guard) and
        # no second start-up; only a forked worker shares the networks and so can help with updates
        self.forked = "fork" in mp.get_all_start_methods()
        self.ctx = mp.get_context("fork" if self.forked else "spawn")
        self.helper = helper if self.forked else "never"
        self.model.share_memory()  # in place: the optimiser keeps its parameters; a forked worker sees them
        self.share = su.UpdateShare(config.n_steps * venv.num_envs,
                                    sum(p.numel() for p in su.critic_params(self.model)), self.ctx)

    def _start_worker(self) -> None:
        forked, ctx = self.forked, self.ctx
        self.conn, child = ctx.Pipe()
        steps = self.venv.env_steps  # a resumed run goes on with fresh draws, as the other loops
        venv_args = {"layout": self.venv.layout, "partner": self.venv.partner, "reward": self.venv.reward_fn,
                     "n_envs": self.venv.num_envs, "horizon": self.venv.horizon, "seed": self.config.seed + steps,
                     "rules": self.venv.rules, "env_steps": steps}
        helps = forked and self.helper != "never"
        self.worker = ctx.Process(target=_worker, args=(child, self.slots.names, self.slots.shapes, venv_args,
                                                        self.config.seed + 11 + steps, self.conn if forked else None,
                                                        self.share if helps else None, self.model if helps else None,
                                                        self.config if helps else None), daemon=True)
        self.worker.start()
        child.close()

    def _actor_arrays(self) -> tuple[list[np.ndarray], list[np.ndarray], bool]:
        lins = self.model.actor_linears()
        return ([lin.weight.detach().numpy().T.copy() for lin in lins],
                [lin.bias.detach().numpy().copy() for lin in lins], self.config.activation == "relu")

    def request(self) -> None:
        """Ask the worker for the next rollout with the current actor."""
        if self.worker is None:
            self._start_worker()
        self.pending = self.next_slot
        self.next_slot = 1 - self.next_slot
        self.conn.send((self.pending, self._actor_arrays()))
        self.share.posted.release()  # wakes a worker waiting for minibatches

    def receive(self) -> None:
        """Wait for the requested rollout; it becomes the buffer the next update learns from."""
        try:
            slot, log = self.conn.recv()
        except EOFError:
            raise MeshError(f"the PPO rollout worker stopped (exit code {self.worker.exitcode}).") from None
        if slot is None:
            raise MeshError(f"the PPO rollout worker failed: {log}")
        self.buf = self.slots.views[slot]
        self.buf_slot = slot
        self.pending = None
        self.venv.episode_log.extend(log)
        n = self.config.n_steps * self.venv.num_envs
        self.num_timesteps += n
        self.venv.env_steps += n

    def prepare(self) -> None:
        """Proximal log-probabilities, the current critic's values and the lag weights of the buffer."""
        buf = self.buf
        steps, n = buf["actions"].shape
        with torch.inference_mode():
            obs = torch.from_numpy(np.concatenate([buf["obs"].reshape(steps * n, -1), buf["last_obs"]]))
            logits, values = self.model(obs)
            logp_all = torch.log_softmax(logits[:steps * n], dim=1)
            acts = torch.from_numpy(buf["actions"].reshape(-1))
            prox = logp_all.gather(1, acts[:, None]).squeeze(1).numpy()
        values = values.numpy()
        self.obs, self.actions, self.rewards, self.dones = buf["obs"], buf["actions"], buf["rewards"], buf["dones"]
        self.values = values[:steps * n].reshape(steps, n)
        self.last_values = values[steps * n:]
        self.logp = prox.reshape(steps, n)
        self.weights = np.minimum(np.exp(prox - buf["logp"].reshape(-1)), MAX_WEIGHT).astype(np.float32)

    # ---- the update, its minibatches' halves shared with the worker -----------------------------------

    def update(self) -> dict[str, float]:
        """``n_epochs`` passes of minibatch PPO over the rollout just prepared, as
        :meth:`FastPPO.update` computes them, the critic's part of each gradient computed by the
        worker when it is free."""
        cfg, share = self.config, self.share
        progress_remaining = 1.0 - self.num_timesteps / self.total_timesteps
        for group in self.opt.param_groups:
            group["lr"] = cfg.lr_final + (cfg.learning_rate - cfg.lr_final) * progress_remaining
        adv, ret = gae(self.rewards, self.values, self.dones, self.last_values, cfg.gamma, cfg.gae_lambda)
        size = adv.size
        share.arrays["ret"][:] = ret.reshape(size)
        obs = torch.from_numpy(self.obs.reshape(size, -1))
        acts = torch.from_numpy(self.actions.reshape(size))
        old_logp = torch.from_numpy(self.logp.reshape(size))
        adv_t, ret_t = torch.from_numpy(adv.reshape(size)), share.tensors["ret"]
        weights = torch.ones(size) if self.weights is None else torch.from_numpy(self.weights.reshape(size))
        params = [p for p in self.model.parameters() if p.requires_grad]
        actor = [p for p in actor_parameters(self.model) if p.requires_grad]
        critic = su.critic_params(self.model)
        perm = share.tensors["perm"]
        with share.lock:
            share.arrays["ictrl"][su.SLOT] = self.buf_slot
        can_offer = self.helper != "never" and bool(actor)  # in the actor's warm-up there is nothing to share
        preferred = self.help_walls[1] is None or self.help_walls[0] is None or \
            self.help_walls[1] <= self.help_walls[0]
        probe = self.help_walls[not preferred] is None or self.updates % HELP_PROBE_EVERY == 0
        self.updates += 1
        worker_free = self.pending is None  # no rollout asked for: the worker is free from the start
        walls, counts, after = [0.0, 0.0], [0, 0], 0  # post-rollout minibatches: seconds, counts (alone, helped)
        clip, last = cfg.clip_range, {}
        for _ in range(cfg.n_epochs):
            perm.copy_(torch.randperm(size, generator=self.gen))
            for start in range(0, size, cfg.batch_size):
                stop = min(start + cfg.batch_size, size)
                idx = perm[start:stop]
                t0 = time.perf_counter()
                if can_offer and not worker_free:
                    worker_free = self.conn.poll()  # its rollout is in: it waits for work
                offer = can_offer and (self.helper == "always" or worker_free and (
                    preferred != (probe and after < HELP_PROBE) if self.helper == "auto" else True))
                su.post(share, start, stop, offer)
                mb_obs = obs.index_select(0, idx)
                if actor:
                    loss, pg_loss, entropy = su.actor_loss(
                        self.model, mb_obs, acts.index_select(0, idx), adv_t.index_select(0, idx),
                        old_logp.index_select(0, idx), weights.index_select(0, idx), self.ent_coef, clip)
                    for p, g in zip(actor, torch.autograd.grad(loss, actor), strict=True):
                        p.grad = g
                by_helper = False
                if offer:
                    # wait for the worker's part at most as long as the actor's part took here
                    patience = None if self.helper == "always" else time.perf_counter() - t0
                    by_helper = su.helper_result(share, patience, self._worker_alive)
                    if not by_helper and self.helper == "always":
                        self._raise_worker_error()
                self.critic_parts[by_helper] += 1
                if by_helper:
                    grad, v_loss = share.tensors["grad"], share.tensors["v_loss"][0]
                else:
                    grad, v_loss = su.critic_gradient(self.model, mb_obs, ret_t.index_select(0, idx), cfg.vf_coef)
                off = 0
                for p in critic:
                    p.grad = grad[off:off + p.numel()].view_as(p)
                    off += p.numel()
                torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
                self.opt.step()
                if worker_free:
                    walls[offer] += time.perf_counter() - t0
                    counts[offer] += 1
                    after += 1
                last = {"v_loss": v_loss} if not actor else {"pg_loss": pg_loss, "v_loss": v_loss, "entropy": entropy}
        for mode in (0, 1):
            if counts[mode] >= HELP_PROBE // 2:
                self.help_walls[mode] = walls[mode] / counts[mode]
        return {k: float(v.detach().mean()) for k, v in last.items()}

    def _worker_alive(self) -> bool:
        return self.worker is not None and self.worker.is_alive()

    def _raise_worker_error(self) -> None:
        code = None if self.worker is None else self.worker.exitcode
        while self.worker is not None and self.conn.poll():
            slot, log = self.conn.recv()
            if slot is None:
                raise MeshError(f"the PPO rollout worker failed: {log}")
        raise MeshError(f"the PPO rollout worker stopped (exit code {code}).")

    def close(self) -> None:
        if self.worker is not None:
            try:
                self.conn.send(None)
                self.share.posted.release()
            except (BrokenPipeError, OSError):
                pass
            self.worker.join(timeout=10)
            if self.worker.is_alive():
                self.worker.terminate()
            self.worker = None
        self.slots.close(unlink=True)
        self.share.close()


def run_overlap(trainer: OverlapPPO, config, workdir: Path, record: Callable[[int, float], dict | None],
                wall_s: Callable[[], float]) -> None:
    """Updates in this process, rollouts in the worker, overlapped, until ``config.total_steps``;
    checkpoints every ``config.checkpoint_every`` steps, as :func:`mesh.learn.fast_ppo.run_fast`."""
    per_roll = config.n_steps * trainer.venv.num_envs
    last_ckpt = trainer.num_timesteps
    try:
        if trainer.num_timesteps < config.total_steps:
            trainer.request()
        while trainer.pending is not None:
            trainer.receive()
            if trainer.num_timesteps < config.total_steps:
                trainer.request()  # the next rollout, with the actor before this update
            trainer.prepare()
            set_schedules(trainer, trainer.num_timesteps - per_roll)
            trainer.update()
            record(trainer.num_timesteps, trainer.ent_coef)
            if trainer.num_timesteps - last_ckpt >= config.checkpoint_every:
                save_checkpoint(trainer, workdir, config, wall_s())
                last_ckpt = trainer.num_timesteps
    finally:
        trainer.close()


__all__ = ["OverlapPPO", "MAX_WEIGHT", "HELPERS", "run_overlap"]
