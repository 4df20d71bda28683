"""The training games: N games of one layout, one learner chef and one fixed partner in each.

Every :meth:`TrainingGames.step` makes one :meth:`Engine.step` call for all N games, one
``featurize`` call and one batched partner inference. All games start together and last
``horizon`` steps, so they also end (and restart) together; at each restart every game draws which
chef the learner plays, so one policy learns both positions. Episodes end at the horizon (no
bootstrap, as in Carroll et al.). The learner's features are scaled into [-1, 1]
(:func:`observation_scale`). Finished episodes' soups and returns are kept in :attr:`episode_log`.

On a layout with hidden orders (``Layout.order_seer``) the games run through
:class:`mesh.env.orders.OrderedEngine`: the learner always plays the chef who does not see the
orders, the partner sees them (its features carry the order), the reward is by order, and the
shaping pays an ingredient only when it is the ordered one. With ``memory`` (an
:class:`mesh.learn.history.EventWindow`) the learner's observations carry the window's features
after the 96.
"""

from __future__ import annotations

import time

import numpy as np

from mesh.env.agent import Agent
from mesh.env.engine import Engine
from mesh.env.events import EV_NOOP, EV_POT_ONION, EV_POT_TOMATO, Events
from mesh.env.features import N_FEATURES, featurize
from mesh.env.gym_env import feature_bounds
from mesh.env.layout import Layout
from mesh.env.orders import OrderedEngine, with_order_features
from mesh.env.state import N_ACTIONS
from mesh.learn.history import EventWindow
from mesh.learn.shaping import SOUP_VALUE, TrainingReward

HORIZON = 400


class TrainingGames:
    """``n_envs`` games of ``layout``; the learner's actions (N,) in, its observations (N, 96) out."""

    n_actions = N_ACTIONS

    def __init__(self, layout: Layout | str, partner: Agent, reward: TrainingReward, n_envs: int = 128,
                 horizon: int = HORIZON, seed: int = 0, rules: str = "2019", env_steps: int = 0,
                 memory: EventWindow | None = None, seat: int | None = None):
        self.engine = Engine(layout, rules=rules)
        self.layout = self.engine.layout
        self.seer = self.layout.order_seer
        if seat is not None and seat not in (0, 1):
            raise ValueError("seat must be 0, 1 or None.")
        self.seat = (1 - self.seer if self.seer >= 0 else None) if seat is None else int(seat)
        if self.seer >= 0:
            self.engine = OrderedEngine(self.engine, seer=self.seer, kinds=self.layout.order_kinds)
        self.memory = memory
        self.n_obs = N_FEATURES + (memory.n_features if memory is not None else 0)
        self.partner = partner
        self.reward_fn = reward
        self.num_envs = int(n_envs)
        self.horizon = int(horizon)
        self.rules = rules
        self.rng = np.random.default_rng(seed)
        self.env_steps = int(env_steps)  # total env steps so far (drives the shaping schedule)
        self.obs_scale = observation_scale(self.layout)
        if memory is not None:  # window features are 0 or 1 already
            self.obs_scale = np.concatenate([self.obs_scale, np.ones(memory.n_features, np.float32)])
        self._rows = np.arange(n_envs)
        self._obs = np.empty((n_envs, 2, N_FEATURES), np.float32)
        self._joint = np.zeros((n_envs, 2), np.int64)
        self.episode_log: list[dict[str, float]] = []  # one row per finished batch of episodes
        self._t0 = time.perf_counter()
        self._start_episodes()

    def _start_episodes(self) -> None:
        n = self.num_envs
        self.learner = self.rng.integers(0, 2, n)
        if self.seat is not None:  # the seats are fixed (under hidden orders, the learner is blind to them)
            self.learner[:] = self.seat
        if self.seer >= 0:  # the orders come from the same generator
            self.state = self.engine.reset(n, seed=int(self.rng.integers(2**31)))
        else:
            self.state = self.engine.reset(n)
        if self.memory is not None:
            self.memory.reset(n)
        self.partner.reset(self.layout, 1 - self.learner)
        self._ret = np.zeros(n, np.float64)
        self._sparse = np.zeros(n, np.float64)

    def _observe(self) -> np.ndarray:
        featurize(self.layout, self.state, out=self._obs, rules=self.rules)
        own = self._obs[self._rows, self.learner]
        if self.memory is not None:
            own = np.concatenate([own, self.memory.features()], axis=1)
        return own * self.obs_scale

    def _partner_view(self) -> np.ndarray:
        if self.seer < 0:
            return self._obs
        return with_order_features(self._obs, self.engine.orders, self.seer, self.engine.n_kinds)

    def reset(self) -> np.ndarray:
        """New episodes in every game; the learner's first observations."""
        self._start_episodes()
        return self._observe()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step of every game with the learner's ``actions``: (observations, rewards, done);
        at the horizon every game is done and the observations are the next episodes' first."""
        n, rows = self.num_envs, self._rows
        partner_actions = self.partner.act(self.state, self._partner_view())
        joint = self._joint
        joint[rows, self.learner] = np.asarray(actions).reshape(-1)
        joint[rows, 1 - self.learner] = partner_actions
        orders = self.engine.orders.copy() if self.seer >= 0 else None
        res = self.engine.step(self.state, joint, check=False)
        self.partner.observe(joint, res)
        if self.memory is not None:
            self.memory.update(self.state, joint, res)
        events = res.events if orders is None else ingredients_by_order(res.events, orders, self.engine.kinds)
        rew = self.reward_fn(res.reward, events, self.learner, self.env_steps)
        self.env_steps += n
        self._ret += rew
        self._sparse += res.reward
        if int(self.state.t[0]) < self.horizon:
            return self._observe(), rew, np.zeros(n, bool)
        soups = self._sparse / SOUP_VALUE  # every game ends together: record, then restart
        self.episode_log.append({
            "env_steps": self.env_steps, "wall_s": time.perf_counter() - self._t0,
            "soups_mean": float(soups.mean()), "sparse_mean": float(self._sparse.mean()),
            "return_mean": float(self._ret.mean()), "shaping_factor": self.reward_fn.factor(self.env_steps),
            "soups_p0": _masked_mean(soups, self.learner == 0), "soups_p1": _masked_mean(soups, self.learner == 1),
        })
        return self.reset(), rew, np.ones(n, bool)

    def seed(self, seed: int) -> None:
        """Restart the learner-position and partner draws from ``seed``."""
        self.rng = np.random.default_rng(seed)
        self.partner.rng = np.random.default_rng(seed + 1)


def ingredients_by_order(events: Events, orders: np.ndarray, kinds: tuple[str, ...]) -> Events:
    """``events`` as the shaping should read them under hidden orders: an ingredient put into a pot
    counts (as ``pot_onion``) only where it is the ingredient of the game's order, else as a no-op."""
    out = events.copy()
    ordered = np.asarray([EV_POT_ONION if k == "onion" else EV_POT_TOMATO for k in kinds], np.int8)[orders]
    pot = (out.code == EV_POT_ONION) | (out.code == EV_POT_TOMATO)
    right = pot & (out.code == ordered[:, None])
    out.code[pot & ~right] = EV_NOOP
    out.code[right] = EV_POT_ONION
    return out


def observation_scale(layout: Layout) -> np.ndarray:
    """Per-feature factors putting every one of the 96 features into [-1, 1] on ``layout``."""
    low, high = feature_bounds(layout)
    return (1.0 / np.maximum(np.maximum(np.abs(low), np.abs(high)), 1.0)).astype(np.float32)


def _masked_mean(x: np.ndarray, mask: np.ndarray) -> float:
    return float(x[mask].mean()) if mask.any() else float("nan")


__all__ = ["TrainingGames", "HORIZON", "observation_scale", "ingredients_by_order"]
