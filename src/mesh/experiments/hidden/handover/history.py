"""The handover kitchens' history tokens: what a history-conditioned cook remembers of past onions.

Tokens (:data:`TOKENS`): the cook putting an onion on the top or bottom handover counter, and the
partner using an onion from the top or bottom counter (into a pot) or clearing one away. A window of
the last :data:`WINDOW` (:class:`mesh.learn.history.EventWindow`) holds the partner's convention
long after the board has forgotten it.
"""

from __future__ import annotations

import numpy as np

from mesh.env.events import EV_PLACE_ONION_COUNTER
from mesh.env.state import GameState
from mesh.experiments.hidden.handover.belief import OTHER, HandoverTracker
from mesh.experiments.hidden.handover.kitchens import COOK, kitchen
from mesh.learn.history import EventWindow

TOKENS = ("placed_top", "placed_bottom", "used_top", "used_bottom", "cleared_top", "cleared_bottom")
WINDOW = 8


class Tokens:
    """``tokenize(state, joint, result)`` for one handover kitchen (the window's callable)."""

    def __init__(self, layout_name: str):
        self.kitchen = kitchen(layout_name)
        self.tracker = HandoverTracker(self.kitchen)

    def reset(self, n: int) -> None:
        self.tracker.reset(n)

    def __call__(self, state: GameState, joint: np.ndarray, result) -> np.ndarray:
        n = state.n
        if self.tracker.taken.shape[0] != n:
            self.tracker.reset(n)
        tok = np.full(n, -1, np.int64)
        code, cell = result.events.code[:, COOK], result.events.cell[:, COOK]
        top, bottom = self.kitchen.handover
        tok[(code == EV_PLACE_ONION_COUNTER) & (cell == top)] = 0
        tok[(code == EV_PLACE_ONION_COUNTER) & (cell == bottom)] = 1
        for g, counter, used in self.tracker.update(state, result):
            if counter != OTHER:
                tok[g] = (2 if used else 4) + counter
        return tok


def window(layout_name: str) -> EventWindow:
    """A fresh window of the handover tokens on ``layout_name``."""
    return EventWindow(len(TOKENS), WINDOW, Tokens(layout_name))


__all__ = ["TOKENS", "WINDOW", "Tokens", "window"]
