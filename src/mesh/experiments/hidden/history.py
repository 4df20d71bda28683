"""The testbed's history tokens: what a history-conditioned cook remembers of past soups.

Tokens (:data:`TOKENS`), read from the board and the score as the cook sees them, never from the
hidden order: the partner stepping onto the left or right signal cell, the cook putting an onion or
a tomato into the pot, a served soup that paid or did not. A window of the last :data:`WINDOW`
(:class:`mesh.learn.history.EventWindow`) is enough to read a partner's convention off its last two
soups: signal, ingredient, paid.
"""

from __future__ import annotations

import numpy as np

from mesh.env.events import EV_POT_ONION, EV_POT_TOMATO, EV_SERVE_SOUP
from mesh.env.state import GameState
from mesh.experiments.hidden.kitchens import COOK, SEER, kitchen
from mesh.learn.history import EventWindow

TOKENS = ("signal_left", "signal_right", "pot_onion", "pot_tomato", "served_paid", "served_unpaid")
WINDOW = 8


class Tokens:
    """``tokenize(state, joint, result)`` for one kitchen (the window's callable)."""

    def __init__(self, layout_name: str):
        self.signal_cells = np.asarray(kitchen(layout_name).signal_cells, np.int64)
        self._last = np.zeros(0, np.int64)

    def __call__(self, state: GameState, joint: np.ndarray, result) -> np.ndarray:
        n = state.n
        if self._last.shape[0] != n:
            self._last = np.full(n, -1, np.int64)
        tok = np.full(n, -1, np.int64)
        pos = state.pos[:, SEER].astype(np.int64)
        arrived = (pos != self._last) & np.isin(pos, self.signal_cells)
        tok[arrived] = (pos[arrived] == self.signal_cells[1]).astype(np.int64)
        self._last = pos.copy()
        code = result.events.code
        tok[code[:, COOK] == EV_POT_ONION] = 2
        tok[code[:, COOK] == EV_POT_TOMATO] = 3
        served = (code == EV_SERVE_SOUP).any(axis=1)
        right = getattr(result, "right", None)
        if right is not None:
            tok[served & (right > 0)] = 4
            tok[served & (right == 0)] = 5
        return tok


def window(layout_name: str) -> EventWindow:
    """A fresh window of the testbed's tokens on ``layout_name``."""
    return EventWindow(len(TOKENS), WINDOW, Tokens(layout_name))


__all__ = ["TOKENS", "WINDOW", "Tokens", "window"]
