"""A window of past events as extra observation features: what a history-conditioned policy sees.

:class:`EventWindow` keeps, per game, the last ``window`` *tokens* of the game's history (newest
first) and gives them as one-hot features, (N, window · n_tokens) float32, appended to a policy's
96 features. What a token is comes from the caller's ``tokenize(state, joint, result) -> (N,)``
(int, -1 for no token this step), called after every step with the state after it: e.g. the
hidden-order testbed's tokens (a partner's signal, an ingredient into the pot, a soup that paid or
did not; :mod:`mesh.experiments.hidden.history`). Training (:class:`mesh.learn.games.TrainingGames`
with ``memory``) and playing (:class:`HistoryAgent`) fill the window alike.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mesh.env.agent import Agent, sample_actions
from mesh.env.features import N_FEATURES
from mesh.env.layout import Layout
from mesh.env.state import GameState

Tokenize = Callable[[GameState, np.ndarray, object], np.ndarray]


class EventWindow:
    """The last ``window`` tokens (of ``n_tokens`` kinds) of every game, as one-hot features."""

    def __init__(self, n_tokens: int, window: int, tokenize: Tokenize):
        self.n_tokens, self.window, self.tokenize = int(n_tokens), int(window), tokenize
        self.tokens = np.full((0, self.window), -1, np.int64)

    @property
    def n_features(self) -> int:
        return self.window * self.n_tokens

    def reset(self, n: int) -> None:
        """N new games with empty histories (and the tokenizer's own state, where it keeps one: ``reset(n)``)."""
        self.tokens = np.full((n, self.window), -1, np.int64)
        if hasattr(self.tokenize, "reset"):
            self.tokenize.reset(n)

    def update(self, state: GameState, joint: np.ndarray, result) -> None:
        """Push the step's tokens (``state`` is the state after the step)."""
        tok = np.asarray(self.tokenize(state, joint, result), np.int64)
        rows = np.flatnonzero(tok >= 0)
        if rows.size:
            self.tokens[rows, 1:] = self.tokens[rows, :-1]
            self.tokens[rows, 0] = tok[rows]

    def features(self) -> np.ndarray:
        """(N, window · n_tokens) float32: slot s holds the one-hot of the s-th newest token."""
        n = self.tokens.shape[0]
        out = np.zeros((n, self.window, self.n_tokens), np.float32)
        g, s = np.nonzero(self.tokens >= 0)
        out[g, s, self.tokens[g, s]] = 1.0
        return out.reshape(n, -1)


class HistoryAgent(Agent):
    """A policy over the 96 features plus an :class:`EventWindow` (a PPO policy trained with one).

    The engine steps the state in place, so the state :meth:`act` saw is the state after the step
    when :meth:`observe` runs; the window is filled from it.
    """

    name = "history"

    def __init__(self, policy, memory: EventWindow, seed: int | None = None, greedy: bool = False,
                 name: str | None = None):
        super().__init__(seed)
        self.policy, self.memory, self.greedy = policy, memory, greedy
        self._state: GameState | None = None
        if name:
            self.name = name

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self.memory.reset(self.n)

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        own = self.own_obs(obs)[:, :N_FEATURES]  # the 96 features (a seer's order is not the cook's to see)
        return self.policy.probs(np.concatenate([own, self.memory.features()], axis=1))

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        self._state = state
        probs = self.action_probs(state, obs)
        return probs.argmax(axis=1) if self.greedy else sample_actions(probs, self.rng)

    def observe(self, joint_actions: np.ndarray, result) -> None:
        if self._state is not None:
            self.memory.update(self._state, joint_actions, result)


__all__ = ["EventWindow", "HistoryAgent", "Tokenize"]
