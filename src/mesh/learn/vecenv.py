"""An SB3 VecEnv over the batched engine: N games, one learner chef and one fixed partner in each.

Every :meth:`step_wait` makes one :meth:`Engine.step` call for all N games, one ``featurize`` call
and one batched partner inference. All games start together and last ``horizon`` steps, so they
also end (and auto-reset) together; at each reset every game draws which chef the learner plays,
so one policy learns both positions. Episodes are marked done at the horizon (no bootstrap, as in
Carroll et al.). The learner's features are scaled into [-1, 1] (:func:`observation_scale`).
Finished episodes' soups and returns are kept in :attr:`episode_log`.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from mesh.env.agent import Agent
from mesh.env.engine import Engine
from mesh.env.features import N_FEATURES, featurize
from mesh.env.gym_env import feature_bounds
from mesh.env.layout import Layout
from mesh.env.state import N_ACTIONS
from mesh.learn.shaping import SOUP_VALUE, TrainingReward

HORIZON = 400


class OvercookedVecEnv(VecEnv):
    """``n_envs`` games of ``layout``; the learner's actions (N,) in, its observations (N, 96) out."""

    def __init__(self, layout: Layout | str, partner: Agent, reward: TrainingReward, n_envs: int = 128,
                 horizon: int = HORIZON, seed: int = 0, rules: str = "2019", env_steps: int = 0):
        self.engine = Engine(layout, rules=rules)
        self.layout = self.engine.layout
        self.partner = partner
        self.reward_fn = reward
        self.horizon = int(horizon)
        self.rules = rules
        self.rng = np.random.default_rng(seed)
        self.env_steps = int(env_steps)  # total env steps so far (drives the shaping schedule)
        self.obs_scale = observation_scale(self.layout)
        low, high = feature_bounds(self.layout)
        obs_space = spaces.Box(low=low * self.obs_scale, high=high * self.obs_scale, shape=(N_FEATURES,),
                               dtype=np.float32)
        self.render_mode = None
        super().__init__(n_envs, obs_space, spaces.Discrete(N_ACTIONS))
        self._rows = np.arange(n_envs)
        self._obs = np.empty((n_envs, 2, N_FEATURES), np.float32)
        self._joint = np.zeros((n_envs, 2), np.int64)
        self._no_info: list[dict[str, Any]] = [{} for _ in range(n_envs)]
        self._actions: np.ndarray | None = None
        self.episode_log: list[dict[str, float]] = []  # one row per finished batch of episodes
        self._t0 = time.perf_counter()
        self._start_episodes()

    # ---- episodes -------------------------------------------------------------------------------

    def _start_episodes(self) -> None:
        n = self.num_envs
        self.state = self.engine.reset(n)
        self.learner = self.rng.integers(0, 2, n)
        self.partner.reset(self.layout, 1 - self.learner)
        self._ret = np.zeros(n, np.float64)
        self._sparse = np.zeros(n, np.float64)

    def _observe(self) -> np.ndarray:
        featurize(self.layout, self.state, out=self._obs, rules=self.rules)
        return self._obs[self._rows, self.learner] * self.obs_scale

    def reset(self) -> np.ndarray:
        self._start_episodes()
        return self._observe()

    # ---- stepping -------------------------------------------------------------------------------

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(-1)

    def step_wait(self):
        n, rows = self.num_envs, self._rows
        partner_actions = self.partner.act(self.state, self._obs)
        joint = self._joint
        joint[rows, self.learner] = self._actions
        joint[rows, 1 - self.learner] = partner_actions
        res = self.engine.step(self.state, joint, check=False)
        self.partner.observe(joint, res)
        rew = self.reward_fn(res.reward, res.events, self.learner, self.env_steps)
        self.env_steps += n
        self._ret += rew
        self._sparse += res.reward
        obs = self._observe()
        if int(self.state.t[0]) < self.horizon:
            return obs, rew, np.zeros(n, bool), self._no_info
        # every game ends together: record, then auto-reset
        soups = self._sparse / SOUP_VALUE
        self.episode_log.append({
            "env_steps": self.env_steps, "wall_s": time.perf_counter() - self._t0,
            "soups_mean": float(soups.mean()), "sparse_mean": float(self._sparse.mean()),
            "return_mean": float(self._ret.mean()), "shaping_factor": self.reward_fn.factor(self.env_steps),
            "soups_p0": _masked_mean(soups, self.learner == 0), "soups_p1": _masked_mean(soups, self.learner == 1),
        })
        infos = [{"terminal_observation": obs[i], "episode": {"r": float(self._ret[i]), "l": self.horizon,
                                                              "t": 0.0}} for i in range(n)]
        obs = self.reset()
        return obs, rew, np.ones(n, bool), infos

    # ---- the rest of the VecEnv interface ---------------------------------------------------------

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def seed(self, seed: int | None = None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
            self.partner.rng = np.random.default_rng(seed + 1)
        return [seed] * self.num_envs


def observation_scale(layout: Layout) -> np.ndarray:
    """Per-feature factors putting every one of the 96 features into [-1, 1] on ``layout``."""
    low, high = feature_bounds(layout)
    return (1.0 / np.maximum(np.maximum(np.abs(low), np.abs(high)), 1.0)).astype(np.float32)


def _masked_mean(x: np.ndarray, mask: np.ndarray) -> float:
    return float(x[mask].mean()) if mask.any() else float("nan")


__all__ = ["OvercookedVecEnv", "HORIZON", "observation_scale"]
