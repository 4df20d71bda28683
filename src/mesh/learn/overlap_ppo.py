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

The worker (forked where the platform can) runs the actor in NumPy (no torch in the worker) and writes each rollout into
shared memory, one of two slots, so nothing large crosses the pipe; what does cross it is the
actor's weights (about 40 kB) one way and the finished episodes' rows the other.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from multiprocessing.shared_memory import SharedMemory
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mesh.errors import MeshError
from mesh.learn.fast_ppo import FastPPO, save_checkpoint, set_schedules
from mesh.learn.vecenv import OvercookedVecEnv
from mesh.threads import single_blas_thread

MAX_WEIGHT = 2.0  # cap on pi_prox / pi_behaviour (it stays near 1 with a lag of one update)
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


def _worker(conn, slot_names: list[str], shapes: dict, venv_args: dict, seed: int, learner_end=None) -> None:
    """The rollout process: on (slot, actor, env_steps) collect one rollout into that slot."""
    if learner_end is not None:  # forked: close the learner's end, so that its exit reaches us as EOF
        learner_end.close()
    slots = _Slots(shapes, slot_names)
    try:
        venv = OvercookedVecEnv(**venv_args)
        rng = np.random.default_rng(seed)
        obs = venv.reset()
        while True:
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

    def __init__(self, venv, config, total_timesteps: int):
        super().__init__(venv, config, total_timesteps)
        n_obs = venv.observation_space.shape[0]
        self.slots = _Slots(_shapes(config.n_steps, venv.num_envs, n_obs))
        self.worker = None
        self.pending: int | None = None  # the slot the worker is filling
        self.next_slot = 0

    def _start_worker(self) -> None:
        # fork where there is one: no re-import of the caller's script (spawn needs a __main__ guard) and
        # no second start-up; the worker runs NumPy and the engine only, never torch's thread pools
        forked = "fork" in mp.get_all_start_methods()
        ctx = mp.get_context("fork" if forked else "spawn")
        self.conn, child = ctx.Pipe()
        steps = self.venv.env_steps  # a resumed run goes on with fresh draws, as the other loops
        venv_args = {"layout": self.venv.layout, "partner": self.venv.partner, "reward": self.venv.reward_fn,
                     "n_envs": self.venv.num_envs, "horizon": self.venv.horizon, "seed": self.config.seed + steps,
                     "rules": self.venv.rules, "env_steps": steps}
        self.worker = ctx.Process(target=_worker, args=(child, self.slots.names, self.slots.shapes, venv_args,
                                                        self.config.seed + 11 + steps,
                                                        self.conn if forked else None), daemon=True)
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

    def receive(self) -> None:
        """Wait for the requested rollout; it becomes the buffer the next update learns from."""
        try:
            slot, log = self.conn.recv()
        except EOFError:
            raise MeshError(f"the PPO rollout worker stopped (exit code {self.worker.exitcode}).") from None
        if slot is None:
            raise MeshError(f"the PPO rollout worker failed: {log}")
        self.buf = self.slots.views[slot]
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

    def close(self) -> None:
        if self.worker is not None:
            try:
                self.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            self.worker.join(timeout=10)
            if self.worker.is_alive():
                self.worker.terminate()
            self.worker = None
        self.slots.close(unlink=True)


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
            trainer.prepare()
            if trainer.num_timesteps < config.total_steps:
                trainer.request()  # the next rollout, with the actor before this update
            set_schedules(trainer, trainer.num_timesteps - per_roll)
            trainer.update()
            record(trainer.num_timesteps, trainer.ent_coef)
            if trainer.num_timesteps - last_ckpt >= config.checkpoint_every:
                save_checkpoint(trainer, workdir, config, wall_s())
                last_ckpt = trainer.num_timesteps
    finally:
        trainer.close()


__all__ = ["OverlapPPO", "MAX_WEIGHT", "run_overlap"]
