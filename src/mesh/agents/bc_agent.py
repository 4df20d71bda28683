"""A behaviour-cloned chef: :class:`BCAgent` wraps a :class:`mesh.policies.bc.BCPolicy`.

It samples from the policy's action distribution (``greedy=True`` takes the argmax). The optional
unsticking rule (Carroll et al. 2019's BC agents; on by default): when the chef's position and
orientation have stayed the same over its last ``stuck_steps`` actions (so ``stuck_steps`` actions
in a row changed nothing about its pose), the actions it took in those steps get probability 0 and
the rest are renormalised before sampling. The rule is kept per game.
"""

from __future__ import annotations

import numpy as np

from mesh.env.agent import Agent, sample_actions
from mesh.env.layout import Layout
from mesh.env.state import GameState


class BCAgent(Agent):
    """One chef in each of N games, acting from a BC policy on its own 96 features."""

    name = "bc"

    def __init__(self, policy, seed: int | None = None, greedy: bool = False, unstick: bool = True,
                 stuck_steps: int = 3, name: str | None = None):
        super().__init__(seed)
        self.policy = policy
        self.greedy = greedy
        self.unstick = unstick
        self.stuck_steps = int(stuck_steps)
        if name:
            self.name = name
        self._pose = np.zeros((0, self.stuck_steps), np.int64)
        self._act = np.zeros((0, self.stuck_steps), np.int64)
        self._filled = 0

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self._pose = np.full((self.n, self.stuck_steps), -1, np.int64)
        self._act = np.zeros((self.n, self.stuck_steps), np.int64)
        self._filled = 0

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        return self.policy.probs(self.own_obs(obs))

    def _own_pose(self, state: GameState) -> np.ndarray:
        rows = np.arange(state.n)
        return state.pos[rows, self.index].astype(np.int64) * 4 + state.ori[rows, self.index]

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        probs = self.action_probs(state, obs)
        if self.index.shape[0] != state.n:  # index given as one int for all games
            self.reset(self.layout, np.broadcast_to(self.index, (state.n,)).copy())
        pose = self._own_pose(state)
        if self.unstick and self._filled >= self.stuck_steps:
            stuck = (self._pose == pose[:, None]).all(axis=1)
            if stuck.any():
                p = probs[stuck].copy()
                rows = np.repeat(np.arange(p.shape[0]), self.stuck_steps)
                p[rows, self._act[stuck].ravel()] = 0.0
                total = p.sum(axis=1, keepdims=True)
                p = np.where(total > 0, p / np.where(total > 0, total, 1.0), probs[stuck])
                probs = probs.copy()
                probs[stuck] = p
        acts = probs.argmax(axis=1).astype(np.int64) if self.greedy else sample_actions(probs, self.rng)
        self._pose = np.roll(self._pose, -1, axis=1)
        self._act = np.roll(self._act, -1, axis=1)
        self._pose[:, -1] = pose
        self._act[:, -1] = acts
        self._filled += 1
        return acts
