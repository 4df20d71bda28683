"""Algorithm 2's belief with human models learned from data: the BC model of each found strategy.

The cook cannot see the order, and pooled over the order every strategy's model predicts the same
moves (the conventions are mirror images). So :class:`DataBelief` keeps, per game, strategy and
possible order, the log-likelihood of the partner's moves since the last soup was served under that
strategy's BC model (:mod:`mesh.experiments.hidden.models`) given that order; when a soup is served,
the score says what the order was (a soup that paid was the order, one that did not was not), and
that order's likelihood joins the strategy's evidence. Between soups the belief marginalises the
order (an even prior). No part of it knows the conventions: only the models fitted to clusters.
"""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp

from mesh.env.features import N_FEATURES
from mesh.experiments.hidden.belief import SoupTracker
from mesh.experiments.hidden.kitchens import SEER, Kitchen
from mesh.policies.bc import BCPolicy

FLOOR = 1e-6  # the least probability a model gives an observed move (a partner's random action)


class DataBelief(SoupTracker):
    """The belief over found strategies in N games, from the partner's moves and the score."""

    def __init__(self, kitchen: Kitchen, models: list[BCPolicy], n_kinds: int = 2):
        self.models, self.n_kinds = list(models), int(n_kinds)
        super().__init__(kitchen)

    def reset(self, n: int) -> None:
        super().reset(n)
        k = len(self.models)
        self.settled = np.zeros((n, k))  # evidence of served soups
        self.pending = np.zeros((n, k, self.n_kinds))  # since the last soup, per possible order
        self._x: np.ndarray | None = None

    def see(self, obs: np.ndarray) -> None:
        """The features of the step about to be played ((N, 2, 96) as the cook sees them)."""
        self._x = np.asarray(obs[:, SEER, :N_FEATURES], np.float32)

    def update(self, state, result, joint: np.ndarray | None = None) -> list[tuple[int, int, int, bool]]:
        """One step: the partner's move (``joint``) scored under every model and order, then the served soups."""
        if joint is not None and self._x is not None:
            n = self._x.shape[0]
            a = np.asarray(joint)[:, SEER]
            for o in range(self.n_kinds):
                x = np.concatenate([self._x, np.zeros((n, self.n_kinds), np.float32)], axis=1)
                x[:, N_FEATURES + o] = 1.0
                for j, model in enumerate(self.models):
                    p = model.probs(x)[np.arange(n), a]
                    self.pending[:, j, o] += np.log(np.maximum(p, FLOOR))
        served = super().update(state, result)
        for g, _s, kind, paid in served:
            if kind >= 0:
                order = kind if paid else 1 - kind
                self.settled[g] += self.pending[g, :, order]
            self.pending[g] = 0.0
        return served

    @property
    def log_belief(self) -> np.ndarray:
        """(N, strategies) log posterior up to a constant: served soups, then the open one marginalised."""
        return self.settled + logsumexp(self.pending, axis=2) - np.log(self.n_kinds)

    def probs(self) -> np.ndarray:
        lb = self.log_belief
        b = np.exp(lb - lb.max(axis=1, keepdims=True))
        return b / b.sum(axis=1, keepdims=True)


__all__ = ["DataBelief", "FLOOR"]
