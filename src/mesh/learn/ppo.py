"""PPO against a fixed partner (PPO_BC and MESH's strategy policies).

Three loops run the same algorithm with the same hyperparameters (``PPOConfig.loop``):
stable-baselines3's PPO (``sb3``), :mod:`mesh.learn.fast_ppo` (``fast``, the same updates in plain
torch without SB3's per-step costs) and :mod:`mesh.learn.overlap_ppo` (``overlap``, the default:
``fast``'s updates while a second process collects the next rollout and, when free, computes the
critic's share of the update). TensorBoard is written by
``sb3`` only.
:func:`train_ppo` trains one policy on :class:`mesh.learn.vecenv.OvercookedVecEnv` (N games, one
batched engine step per VecEnv step), writes its learning curve to ``curve.csv`` (and TensorBoard
when installed), checkpoints every ``checkpoint_every`` steps into its work folder and resumes from
the last checkpoint when run again with the same config. The trained actor is exported as a small
torch-free-to-run payload (:func:`export_policy`, read by :class:`mesh.policies.ppo.PPOPolicy`) that
:class:`mesh.agents.ppo_agent.PPOAgent` plays.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from mesh.env.agent import Agent
from mesh.env.layout import load_layout
from mesh.errors import MeshError
from mesh.learn import fast_ppo, overlap_ppo
from mesh.learn.actor import actor_linears, actor_parameters
from mesh.learn.shaping import RewardConfig, TrainingReward
from mesh.learn.vecenv import OvercookedVecEnv, observation_scale
from mesh.paths import atomic_write_text

ACTIVATIONS = ("relu", "tanh")
INIT_ACTORS = ("", "bc")
# "sb3": stable-baselines3's PPO; "fast": the same algorithm in plain torch (mesh.learn.fast_ppo);
# "overlap": fast's updates while a second process collects the next rollout (mesh.learn.overlap_ppo);
# "multi": fast's algorithm, several policies together in one process (mesh.learn.multi_ppo.train_many);
# one policy alone runs as "fast"
LOOPS = ("sb3", "fast", "overlap", "multi")
CURVE_FIELDS = ("env_steps", "wall_s", "soups_mean", "soups_p0", "soups_p1", "sparse_mean", "return_mean",
                "shaping_factor", "ent_coef", "steps_per_s", "eval_p0", "eval_p1")


@dataclass
class PPOConfig:
    """Every PPO hyperparameter (saved beside the trained policy)."""

    total_steps: int = 6_000_000
    n_envs: int = 128
    n_steps: int = 400  # steps per env per rollout (one 400-step episode)
    n_epochs: int = 4
    batch_size: int = 2048  # SB3 minibatch size (small: many updates per sample)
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
    loop: str = "overlap"  # which implementation of the same PPO runs: LOOPS (not part of a job's key)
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
        if self.loop not in LOOPS:
            raise MeshError(f"unknown PPO loop {self.loop!r}; choose one of {', '.join(LOOPS)}.")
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
        return cls(**d)


@dataclass
class PPOResult:
    """What :func:`train_ppo` returns: the exported policy, its curve and summary metrics."""

    payload: dict[str, Any]
    curve: list[dict[str, float]]
    metrics: dict[str, Any]


# ---- schedules and callbacks ------------------------------------------------------------------------

def _linear(start: float, end: float) -> Callable[[float], float]:
    """SB3 schedule: ``progress_remaining`` 1 -> 0 maps ``start`` -> ``end``."""
    return lambda remaining: end + (start - end) * remaining


def _recorder(venv, config: PPOConfig, workdir: Path, progress, writer_state: dict, layout: str,
              evaluate: Callable[[dict], tuple[float, float]] | None, eval_every: int,
              actor: Callable[[], Any]) -> Callable[[int, float], dict | None]:
    """``record(env_steps, ent_coef)``, called after each rollout by either loop: the learning-curve
    row of the episodes that ended (with an ``h_proxy`` check every ``eval_every`` steps), progress."""

    def record(env_steps: int, ent_coef: float) -> dict | None:
        log = venv.episode_log
        if not log:
            return None
        row = dict(log[-1])
        venv.episode_log.clear()
        now = time.perf_counter()
        row["wall_s"] = writer_state["wall0"] + (now - writer_state["t0"])
        row["env_steps"] = int(env_steps)
        row["ent_coef"] = float(ent_coef)
        dt = now - writer_state["last_t"]
        row["steps_per_s"] = (row["env_steps"] - writer_state["last_steps"]) / dt if dt > 0 else float("nan")
        if evaluate is not None and row["env_steps"] - writer_state["last_eval"] >= eval_every:
            row["eval_p0"], row["eval_p1"] = evaluate(export_policy(actor(), config, layout))
            writer_state["last_eval"] = row["env_steps"]
        writer_state["last_t"], writer_state["last_steps"] = time.perf_counter(), row["env_steps"]
        _append_curve(workdir / "curve.csv", row)
        writer_state["rows"].append(row)
        if progress is not None:
            progress(row)
        return row

    return record


def _make_callback(config: PPOConfig, workdir: Path, writer_state: dict, record):
    class _Callback(BaseCallback):
        """Entropy schedule, learning-curve rows, checkpoints and progress after each rollout."""

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:
            frac = min(1.0, self.model.num_timesteps / config.total_steps)
            self.model.ent_coef = config.ent_coef + (config.ent_coef_final - config.ent_coef) * frac
            learn_actor = self.model.num_timesteps >= config.actor_warmup_steps
            for param in actor_parameters(self.model.policy):
                param.requires_grad_(learn_actor)

        def _on_rollout_end(self) -> None:
            row = record(self.model.num_timesteps, self.model.ent_coef)
            if row is None:
                return
            for key in ("soups_mean", "soups_p0", "soups_p1", "return_mean", "shaping_factor", "steps_per_s"):
                self.logger.record(f"mesh/{key}", row[key])
            if row["env_steps"] - writer_state["last_ckpt"] >= config.checkpoint_every:
                _save_checkpoint(self.model, workdir, config, row["wall_s"])
                writer_state["last_ckpt"] = row["env_steps"]

    return _Callback()






def init_actor_from_bc(policy, bc, obs_scale: np.ndarray) -> None:
    """Copy a BC network into the SB3 actor, so that PPO starts from the human model's policy.

    The BC net reads ``(x - mean) / std``, the PPO actor ``x * obs_scale``; the first layer is
    rewritten so that both compute the same logits: ``W' = W / (std * scale)``, ``b' = b - W (mean / std)``.
    """
    lins = actor_linears(policy)
    shapes = [tuple(lin.weight.shape) for lin in lins]
    if shapes != [tuple(w.shape) for w in bc.weights]:
        raise MeshError(f"the BC network's layers {[tuple(w.shape) for w in bc.weights]} do not match the PPO "
                        f"actor's {shapes}; set net_arch to the BC hidden sizes.")
    w0 = np.asarray(bc.weights[0], np.float64)
    mean, std = np.asarray(bc.mean, np.float64), np.asarray(bc.std, np.float64)
    first_w = w0 / (std * np.asarray(obs_scale, np.float64))[None, :]
    first_b = np.asarray(bc.biases[0], np.float64) - w0 @ (mean / std)
    weights = [first_w, *bc.weights[1:]]
    biases = [first_b, *bc.biases[1:]]
    with torch.no_grad():
        for lin, w, b in zip(lins, weights, biases, strict=True):
            lin.weight.copy_(torch.as_tensor(np.asarray(w), dtype=lin.weight.dtype))
            lin.bias.copy_(torch.as_tensor(np.asarray(b), dtype=lin.bias.dtype))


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


def _save_checkpoint(model, workdir: Path, config: PPOConfig, wall_s: float) -> None:
    tmp = workdir / "checkpoint.tmp.zip"
    model.save(tmp)
    tmp.replace(workdir / "checkpoint.zip")
    meta = {"env_steps": int(model.num_timesteps), "wall_s": wall_s, "config": config.to_dict()}
    atomic_write_text(workdir / "checkpoint.json", json.dumps(meta, indent=2) + "\n")


def _truncate_curve(path: Path, env_steps: int) -> None:
    """Drop curve rows written after the checkpoint a resumed run starts from."""
    rows = [r for r in read_curve(path) if r.get("env_steps", 0) <= env_steps]
    path.unlink(missing_ok=True)
    for r in rows:
        _append_curve(path, r)


# ---- training ---------------------------------------------------------------------------------------

def train_ppo(layout: str, partner: Agent, config: PPOConfig, workdir: Path,
              progress: Callable[[dict], None] | None = None, tensorboard: bool = True,
              evaluate: Callable[[dict], tuple[float, float]] | None = None, eval_every: int = 500_000,
              init_policy=None) -> PPOResult:
    """Train PPO on ``layout`` with the fixed ``partner``; resume from ``workdir``'s checkpoint if any.

    With ``config.init_actor == "bc"`` the actor starts as ``init_policy`` (a
    :class:`mesh.policies.bc.BCPolicy`, by default the partner's own network) and, for the first
    ``config.actor_warmup_steps`` steps, only the critic learns.

    ``evaluate(payload) -> (reward position 0, reward position 1)``, when given, is called every
    ``eval_every`` env steps and its figures go into the curve (``eval_p0``, ``eval_p1``); its time
    counts in ``wall_s`` like the rest.
    """
    config.validate()
    torch.set_num_threads(config.threads)
    torch.distributions.Distribution.set_default_validate_args(False)  # ~10% faster rollouts
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    reward = TrainingReward(config.reward)
    venv = OvercookedVecEnv(layout, partner, reward, n_envs=config.n_envs, horizon=config.horizon, seed=config.seed)
    if config.loop == "sb3":
        model, start_steps, wall0 = _sb3_start_or_resume(venv, config, workdir, tensorboard)
        actor = model.policy
    else:
        make = overlap_ppo.OverlapPPO if config.loop == "overlap" else fast_ppo.FastPPO
        model, start_steps, wall0 = fast_ppo.start_or_resume(venv, config, workdir, make)
        actor = model.model
    if start_steps:
        _truncate_curve(workdir / "curve.csv", start_steps)
    else:
        (workdir / "curve.csv").unlink(missing_ok=True)
        if config.init_actor == "bc":
            bc = init_policy if init_policy is not None else getattr(partner, "policy", None)
            if bc is None or not hasattr(bc, "mean"):
                raise MeshError("init_actor 'bc' needs a BC policy to start from; the partner has none.")
            init_actor_from_bc(actor, bc, venv.obs_scale)
    state = {"t0": time.perf_counter(), "wall0": wall0, "last_t": time.perf_counter(), "last_steps": start_steps,
             "last_ckpt": start_steps, "last_eval": start_steps, "rows": []}
    record = _recorder(venv, config, workdir, progress, state, layout, evaluate, eval_every, lambda: actor)
    remaining = config.total_steps - start_steps
    if config.loop == "sb3":
        if remaining > 0:
            model.learn(remaining, callback=_make_callback(config, workdir, state, record),
                        reset_num_timesteps=start_steps == 0, progress_bar=False)
    else:
        run = overlap_ppo.run_overlap if config.loop == "overlap" else fast_ppo.run_fast
        run(model, config, workdir, record, lambda: wall0 + (time.perf_counter() - state["t0"]))
    wall_s = wall0 + (time.perf_counter() - state["t0"])
    curve = read_curve(workdir / "curve.csv")
    payload = export_policy(actor, config, layout)
    tail = curve[-max(1, len(curve) // 10):] if curve else []
    metrics = {"env_steps": int(model.num_timesteps), "train_wall_s": round(wall_s, 1),
               "env_steps_per_s": round(model.num_timesteps / wall_s, 1) if wall_s > 0 else None,
               "resumed_from": start_steps, "loop": config.loop,
               "final_soups_mean": _mean([r["soups_mean"] for r in tail]),
               "final_soups_p0": _mean([r.get("soups_p0", math.nan) for r in tail]),
               "final_soups_p1": _mean([r.get("soups_p1", math.nan) for r in tail])}
    return PPOResult(payload, curve, metrics)


def _sb3_start_or_resume(venv, config: PPOConfig, workdir: Path, tensorboard: bool):
    """The SB3 model, resumed from ``workdir``'s checkpoint when its config matches; returns
    (model, steps it resumed from, wall seconds of the earlier runs)."""
    ckpt, meta_path = workdir / "checkpoint.zip", workdir / "checkpoint.json"
    tb = str(workdir / "tb") if tensorboard and _has_tensorboard() else None
    if ckpt.exists() and meta_path.exists() and json.loads(meta_path.read_text())["config"] == config.to_dict():
        meta = json.loads(meta_path.read_text())
        model = PPO.load(ckpt, env=venv, device="cpu", tensorboard_log=tb)
        # the steps come from checkpoint.zip itself (a kill between the two writes leaves the .json behind)
        start_steps, wall0 = int(model.num_timesteps), float(meta["wall_s"])
        venv.env_steps = start_steps
        venv.seed(config.seed + start_steps)
        return model, start_steps, wall0
    act = torch.nn.ReLU if config.activation == "relu" else torch.nn.Tanh
    arch = list(config.net_arch)
    model = PPO(
        "MlpPolicy", venv, learning_rate=_linear(config.learning_rate, config.lr_final),
        n_steps=config.n_steps, batch_size=config.batch_size, n_epochs=config.n_epochs, gamma=config.gamma,
        gae_lambda=config.gae_lambda, clip_range=config.clip_range, ent_coef=config.ent_coef,
        vf_coef=config.vf_coef, max_grad_norm=config.max_grad_norm, seed=config.seed, device="cpu",
        policy_kwargs={"net_arch": {"pi": arch, "vf": arch}, "activation_fn": act}, tensorboard_log=tb,
        verbose=0)
    return model, 0, 0.0


def _mean(xs: list[float]) -> float | None:
    xs = [x for x in xs if x == x]
    return float(np.mean(xs)) if xs else None


def _has_tensorboard() -> bool:
    try:
        import tensorboard  # noqa: F401, PLC0415  tensorboard: optional, curves are logged to it when installed
    except ImportError:
        return False
    return True


# ---- the exported policy ----------------------------------------------------------------------------

def export_policy(model, config: PPOConfig, layout: str) -> dict[str, Any]:
    """The actor of a trained model (an SB3 model or policy, or the ``fast`` loop's network) as plain
    tensors: hidden Linear layers then the action head."""
    lins = actor_linears(getattr(model, "policy", model))

    scale = torch_tensor(observation_scale(load_layout(layout)))
    return {"format": "mesh-ppo-1", "layout": layout, "activation": config.activation, "obs_scale": scale,
            "weights": [lin.weight.detach().cpu().clone() for lin in lins],
            "biases": [lin.bias.detach().cpu().clone() for lin in lins],
            "config": json.dumps(config.to_dict())}


def torch_tensor(x: np.ndarray):
    return torch.from_numpy(np.ascontiguousarray(x))


__all__ = ["LOOPS", "PPOConfig", "PPOResult", "train_ppo", "init_actor_from_bc", "export_policy", "read_curve",
           "CURVE_FIELDS"]
