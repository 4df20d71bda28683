"""What a cook can learn of its partner's convention from the board and the score alone.

:class:`ConventionBelief` follows N games: the signal cell the partner last stood on since the last
soup left the pot, the signal and ingredient each soup was started on (the first ingredient into
the empty pot), and, when a soup is served, whether it paid. A soup that paid says its ingredient
was the order; one that did not says the other was. Each class (:data:`CLASSES`) shows orders on
the signal cells in its own way, so every served soup is evidence: the class under which the
signal meant the order gains, the other loses (likelihoods 1 − ``noise`` and ``noise``: partners
sometimes act at random). The belief is what the label-given adaptive cooks act on.
"""

from __future__ import annotations

import numpy as np

from mesh.env.events import EV_PICKUP_SOUP_POT, EV_POT_ONION, EV_POT_TOMATO, EV_SERVE_SOUP, F_POT_WAS_EMPTY
from mesh.env.state import GameState
from mesh.experiments.hidden.kitchens import SEER, Kitchen
from mesh.experiments.hidden.partners import CLASSES, CONVENTION

NOISE = 0.05


def decode(label: int, cell: int) -> int:
    """The order (0 onion, 1 tomato) class ``label`` shows on signal cell ``cell`` (0 left, 1 right)."""
    return CONVENTION[label].index(cell)


class ConventionBelief:
    """The belief over the partner's class in N games, from what the cook sees."""

    def __init__(self, kitchen: Kitchen, noise: float = NOISE):
        self.kitchen, self.noise = kitchen, float(noise)
        self.cells = np.asarray(kitchen.signal_cells, np.int64)
        self.reset(0)

    def reset(self, n: int) -> None:
        self.signal = np.full(n, -1, np.int64)  # signal cell shown since the last soup left the pot
        self.soup_signal = np.full(n, -1, np.int64)  # the signal the current soup was started on
        self.soup_kind = np.full(n, -1, np.int64)  # its ingredient (0 onion, 1 tomato)
        self.log_belief = np.zeros((n, len(CLASSES)))
        self.evidence = np.zeros(n, np.int64)  # served soups that were evidence

    def update(self, state: GameState, result) -> None:
        """One step: ``state`` after it, ``result`` its step result (with ``right`` under orders)."""
        pos = state.pos[:, SEER].astype(np.int64)
        on = np.isin(pos, self.cells)
        self.signal[on] = (pos[on] == self.cells[1]).astype(np.int64)
        code, flags = result.events.code, result.events.flags
        first = ((code == EV_POT_ONION) | (code == EV_POT_TOMATO)) & ((flags & F_POT_WAS_EMPTY) != 0)
        for g, p in np.argwhere(first):
            self.soup_signal[g] = self.signal[g]
            self.soup_kind[g] = 0 if code[g, p] == EV_POT_ONION else 1
        self.signal[(code == EV_PICKUP_SOUP_POT).any(axis=1)] = -1
        right = getattr(result, "right", None)
        for g in np.flatnonzero((code == EV_SERVE_SOUP).any(axis=1)):
            s, kind = int(self.soup_signal[g]), int(self.soup_kind[g])
            if s >= 0 and kind >= 0 and right is not None:
                order = kind if right[g] > 0 else 1 - kind
                for c in range(len(CLASSES)):
                    self.log_belief[g, c] += np.log(1 - self.noise if decode(c, s) == order else self.noise)
                self.evidence[g] += 1
            self.soup_signal[g] = self.soup_kind[g] = -1
            self.signal[g] = -1

    def probs(self) -> np.ndarray:
        """(N, classes) posterior from an even prior."""
        b = np.exp(self.log_belief - self.log_belief.max(axis=1, keepdims=True))
        return b / b.sum(axis=1, keepdims=True)


__all__ = ["ConventionBelief", "decode", "NOISE"]
