"""Training rewards for PPO, read from the engine's events and batched over N games.

Two built-in kinds (:class:`RewardConfig`):

* ``baseline`` (PPO_BC, Carroll et al. 2019): the shared soup value (20 per soup) plus the
  learner's shaping (+3 onion in pot, +3 useful dish, +5 soup picked up from a pot), the shaping
  multiplied by a factor annealed linearly from 1 to 0 over ``shaping_horizon`` environment steps;
* ``strategy`` (MESH, paper §IV-B): ``theta . phi`` over the six IRL event features of the team
  (:func:`event_features`), ``theta`` rescaled so that its largest weight is worth ``theta_scale``
  (the dataclass default is one soup, 20; the library uses 5), plus the same annealed shaping. With ``task_reward`` the shared soup
  value is added: the IRL term then acts as a strategy-specific, never-annealed shaping on top of
  the task. ``mesh train`` uses that (``theta_scale`` 5) for the strategy policies, because the
  MaxEnt weights learnt from a few teams are often negative on steps every soup needs (a dish
  pick-up), and θᵀφ alone then pays the agent for not cooking.

Further kinds are plugins (:func:`register_reward_kind`): ``make(config)`` returns the callable
``reward(sparse, events, learner, env_steps) -> (N,) float32`` (raising :class:`MeshError` for
settings it cannot use), to which the same annealed shaping is added. A kind not registered in this
process is looked up among the ``mesh.rewards`` entry points (``kind = "module:make"`` in
pyproject.toml), so that a worker process that unpickles a job finds it too. Its parameters travel in
:data:`PLUGIN_FIELDS` (e.g. the ground-truth experiment's ``hidden_utility``,
:mod:`mesh.experiments.ground_truth.utility`: weights over the learner's own event features and the
layout's pot cells).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from importlib.metadata import entry_points

import numpy as np

from mesh.env.events import Events
from mesh.env.rewards import CARROLL_SHAPING, SHAPING_MODES, shaping_rewards
from mesh.errors import MeshError
from mesh.learn.irl_features import FEATURE_NAMES, N_IRL_FEATURES
from mesh.learn.irl_features import event_features as _irl_event_features

EVENT_FEATURES = FEATURE_NAMES
N_EVENT_FEATURES = N_IRL_FEATURES
SOUP_VALUE = 20.0
BUILT_IN_KINDS = ("baseline", "strategy")
PLUGIN_FIELDS = ("utility", "pots")  # parameters of a plugin kind: in a config's dict only where set
ENTRY_POINTS = "mesh.rewards"  # entry-point group of the plugin kinds: kind = "module:make"

Reward = Callable[[np.ndarray, Events, np.ndarray, float], np.ndarray]
_PLUGINS: dict[str, Callable[[RewardConfig], Reward]] = {}


def register_reward_kind(kind: str, make: Callable[[RewardConfig], Reward]) -> None:
    """Make ``RewardConfig(kind=kind)`` train on ``make(config)``: a callable ``(sparse, events,
    learner, env_steps) -> (N,) float32`` (the annealed shaping is added to it as to every kind)."""
    if kind in BUILT_IN_KINDS:
        raise ValueError(f"reward kind {kind!r} is built in")
    _PLUGINS[kind] = make


def plugin_kind(kind: str) -> Callable[[RewardConfig], Reward] | None:
    """The ``make`` of plugin ``kind``: registered here, else loaded from its ``mesh.rewards`` entry point."""
    if kind not in _PLUGINS:
        for ep in entry_points(group=ENTRY_POINTS):
            if ep.name == kind:
                try:
                    make = ep.load()
                except ModuleNotFoundError as exc:  # a plugin whose module is not installed: as if absent
                    if exc.name != ep.module:
                        raise
                    continue
                _PLUGINS.setdefault(kind, make)
    return _PLUGINS.get(kind)


def reward_kinds() -> list[str]:
    """Every reward kind: the built-in ones, then the plugins (registered or declared as entry points)."""
    return [*BUILT_IN_KINDS, *sorted({*_PLUGINS, *(ep.name for ep in entry_points(group=ENTRY_POINTS))})]


def event_features(events: Events) -> np.ndarray:
    """The six IRL features of each chef for one step of N games: float32 (N, 2, 6)."""
    return _irl_event_features(events.code, events.flags)


def scale_theta(theta, value: float = SOUP_VALUE) -> np.ndarray:
    """IRL weights rescaled so that the largest absolute weight equals ``value`` (one soup)."""
    th = np.asarray(theta, np.float64).reshape(-1)
    if th.shape != (N_EVENT_FEATURES,) or not np.all(np.isfinite(th)):
        raise MeshError(f"strategy reward weights must be {N_EVENT_FEATURES} finite numbers, got {theta!r}.")
    top = float(np.max(np.abs(th)))
    if top == 0.0:
        raise MeshError("strategy reward weights are all zero; the IRL step produced no reward.")
    return (th * (value / top)).astype(np.float32)


@dataclass
class RewardConfig:
    """What PPO maximises: ``kind`` baseline, strategy or a plugin's, the shaping schedule, the IRL weights."""

    kind: str = "baseline"
    theta: list[float] = field(default_factory=list)  # raw IRL weights (strategy only)
    shaping_horizon: float = 2.5e6  # env steps over which the shaping factor falls from 1 to 0
    shaping_mode: str = "own"  # "own": the learner's own shaping events; "shared": both chefs'
    team_features: bool = True  # strategy reward over both chefs' events (the team's strategy)
    task_reward: bool = False  # strategy only: add the shared soup value to theta . phi
    theta_scale: float = SOUP_VALUE  # strategy only: the largest |weight| after rescaling
    utility: list[float] = field(default_factory=list)  # a plugin kind's weights (hidden_utility: own features)
    pots: list[int] = field(default_factory=list)  # a plugin kind's cells (hidden_utility: the layout's pots)

    def to_dict(self) -> dict:
        """The settings as a dict; the plugin fields only where set, so that every other reward's
        dict (and the job keys made from it) is what it was before they existed."""
        d = asdict(self)
        for name in PLUGIN_FIELDS:
            if not d[name]:
                del d[name]
        return d

    def validate(self) -> None:
        make = None if self.kind in BUILT_IN_KINDS else plugin_kind(self.kind)
        if self.kind not in BUILT_IN_KINDS and make is None:
            raise MeshError(f"unknown reward kind {self.kind!r}; choose one of {', '.join(reward_kinds())}.")
        if self.shaping_mode not in SHAPING_MODES:
            raise MeshError(f"unknown shaping mode {self.shaping_mode!r}; choose 'own' or 'shared'.")
        if self.shaping_horizon < 0:
            raise MeshError("the reward-shaping horizon must be at least 0 steps.")
        if self.kind == "strategy":
            scale_theta(self.theta)
            if not self.theta_scale > 0:
                raise MeshError("the strategy reward scale (theta_scale) must be positive.")
        if make is not None:
            make(self)  # a plugin checks its own settings


class TrainingReward:
    """Callable giving the learner's reward (N,) for one step, given the env steps done so far."""

    def __init__(self, config: RewardConfig):
        config.validate()
        self.config = config
        self.weights = scale_theta(config.theta, config.theta_scale) if config.kind == "strategy" else None
        self.plugin = None if config.kind in BUILT_IN_KINDS else plugin_kind(config.kind)(config)

    def factor(self, env_steps: float) -> float:
        """The shaping multiplier after ``env_steps`` steps: 1 falling linearly to 0."""
        h = self.config.shaping_horizon
        return 0.0 if h <= 0 else max(0.0, 1.0 - env_steps / h)

    def __call__(self, sparse: np.ndarray, events: Events, learner: np.ndarray, env_steps: float) -> np.ndarray:
        n = sparse.shape[0]
        rows = np.arange(n)
        if self.plugin is not None:
            out = np.asarray(self.plugin(sparse, events, learner, env_steps), np.float32)
        elif self.weights is None:
            out = np.asarray(sparse, np.float32).copy()
        else:
            feats = event_features(events)
            feats = feats.sum(axis=1) if self.config.team_features else feats[rows, learner]
            out = feats @ self.weights
            if self.config.task_reward:
                out = out + np.asarray(sparse, np.float32)
        f = self.factor(env_steps)
        if f > 0.0:
            dense = shaping_rewards(events, CARROLL_SHAPING)
            own = dense.sum(axis=1) if self.config.shaping_mode == "shared" else dense[rows, learner]
            out += np.float32(f) * own
        return out


__all__ = ["EVENT_FEATURES", "N_EVENT_FEATURES", "SOUP_VALUE", "BUILT_IN_KINDS", "PLUGIN_FIELDS", "Reward",
           "RewardConfig", "TrainingReward", "event_features", "plugin_kind", "register_reward_kind", "reward_kinds",
           "scale_theta"]
