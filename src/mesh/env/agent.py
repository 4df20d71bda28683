"""The one agent interface every policy implements: BC, PPO, MoE, scripted, a human over a socket.

It lives beside the engine because the game wrappers (:mod:`mesh.env.gym_env`,
:mod:`mesh.env.pettingzoo_env`) play their partner through it; the agents themselves are in
:mod:`mesh.agents` (``mesh.agents`` re-exports :class:`Agent`, :class:`RandomAgent`, :class:`StayAgent`).

An agent plays one chef in each of N games at once. The harness (evaluation, the web study)
calls, for every step:

1. ``act(state, obs)`` -> actions of shape (N,) in 0..5, for the chef at ``index`` of each game;
2. the engine steps the joint action;
3. ``observe(joint_actions, result)`` so that adaptive agents (MESH's MoE) can update.

``obs`` is the engine's per-player feature array of shape (N, 2, D) (``mesh.env.features``): row
``obs[:, i]`` is player i's own view. ``index`` (N,) says which chef the agent plays in each game.
"""

from __future__ import annotations

import numpy as np

from mesh.env.layout import Layout
from mesh.env.state import N_ACTIONS, GameState


class Agent:
    """Base class: subclasses implement :meth:`action_probs` or override :meth:`act`."""

    name: str = "agent"

    def __init__(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)
        self.layout: Layout | None = None
        self.index = np.zeros(0, dtype=np.int64)

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        """Start N new games on ``layout``; ``index`` ((N,) array, or an int with ``n``) is the chef played."""
        self.layout = layout
        idx = np.atleast_1d(np.asarray(index, dtype=np.int64))
        if n is not None and idx.shape[0] == 1:
            idx = np.full(n, int(idx[0]), dtype=np.int64)
        self.index = idx

    @property
    def n(self) -> int:
        return int(self.index.shape[0])

    def own_obs(self, obs: np.ndarray) -> np.ndarray:
        """The agent's own rows of a (N, 2, D) observation array: (N, D)."""
        return obs[np.arange(obs.shape[0]), self.index]

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        """Action distribution per game, shape (N, 6)."""
        raise NotImplementedError

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        """Sample one action per game from :meth:`action_probs`."""
        probs = self.action_probs(state, obs)
        return sample_actions(probs, self.rng)

    def observe(self, joint_actions: np.ndarray, result) -> None:
        """Called after each step with the (N, 2) joint action and the engine's StepResult."""

    def beliefs(self) -> np.ndarray | None:
        """An adaptive agent's current belief over strategies, (N, K); None for others."""
        return None


def sample_actions(probs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One action per row of an (N, 6) probability array (inverse-CDF sampling, vectorised)."""
    cdf = np.cumsum(probs, axis=1)
    u = rng.random((probs.shape[0], 1)) * cdf[:, -1:]
    return np.minimum((u > cdf).sum(axis=1), N_ACTIONS - 1).astype(np.int64)


class RandomAgent(Agent):
    """Uniformly random actions."""

    name = "random"

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        return np.full((state.n, N_ACTIONS), 1.0 / N_ACTIONS)


class StayAgent(Agent):
    """Never moves: the do-nothing partner."""

    name = "stay"

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        probs = np.zeros((state.n, N_ACTIONS))
        probs[:, 4] = 1.0
        return probs
