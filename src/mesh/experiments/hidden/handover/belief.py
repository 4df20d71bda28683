"""What a cook can learn of a handover partner's convention from what it sees.

:class:`HandoverTracker` follows every onion the partner takes off the divider: from which counter
(0 top handover, 1 bottom handover, 2 any other) and what it did with it: put it into a pot (*used*:
that was its counter) or cleared it away onto its own counters (*cleared*: it was not). Each
outcome at a handover counter is evidence for one class (likelihoods 1 − ``noise`` and ``noise``:
partners sometimes act at random); :class:`HandoverBelief` is the belief the label-given cooks act on.
"""

from __future__ import annotations

import numpy as np

from mesh.env.events import EV_PICKUP_ONION_COUNTER, EV_PLACE_ONION_COUNTER, EV_POT_ONION
from mesh.env.state import GameState
from mesh.experiments.hidden.handover.kitchens import PARTNER, HandoverKitchen
from mesh.experiments.hidden.handover.partners import CLASSES

NOISE = 0.05
OTHER = 2  # an onion taken from a divider counter that is not a handover counter


class HandoverTracker:
    """Per game, the onions the partner took off the divider and what became of them."""

    def __init__(self, kitchen: HandoverKitchen):
        self.kitchen = kitchen
        self.divider = np.asarray(kitchen.divider, np.int64)
        self.reset(0)

    def reset(self, n: int) -> None:
        self.taken = np.full(n, -1, np.int64)  # where the onion in the partner's hand came from

    def update(self, state: GameState, result) -> list[tuple[int, int, bool]]:
        """One step: the partner's onions settled in it, as ``(game, counter, used)``."""
        code, cell = result.events.code[:, PARTNER], result.events.cell[:, PARTNER]
        out = []
        for g in np.flatnonzero(code == EV_PICKUP_ONION_COUNTER):
            c = int(cell[g])
            if c in self.kitchen.handover:
                self.taken[g] = self.kitchen.handover.index(c)
            elif c in self.kitchen.divider:
                self.taken[g] = OTHER
            else:
                self.taken[g] = -1
        for g in np.flatnonzero(((code == EV_POT_ONION) | (code == EV_PLACE_ONION_COUNTER)) & (self.taken >= 0)):
            out.append((int(g), int(self.taken[g]), bool(code[g] == EV_POT_ONION)))
            self.taken[g] = -1
        return out


class HandoverBelief(HandoverTracker):
    """The belief over the partner's class in N games, from the onions it used and cleared."""

    def __init__(self, kitchen: HandoverKitchen, noise: float = NOISE):
        self.noise = float(noise)
        super().__init__(kitchen)

    def reset(self, n: int) -> None:
        super().reset(n)
        self.log_belief = np.zeros((n, len(CLASSES)))
        self.evidence = np.zeros(n, np.int64)

    def update(self, state: GameState, result) -> list[tuple[int, int, bool]]:
        settled = super().update(state, result)
        for g, counter, used in settled:
            if counter == OTHER:
                continue
            for c in range(len(CLASSES)):
                own = c == counter
                self.log_belief[g, c] += np.log(1 - self.noise if own == used else self.noise)
            self.evidence[g] += 1
        return settled

    def probs(self) -> np.ndarray:
        b = np.exp(self.log_belief - self.log_belief.max(axis=1, keepdims=True))
        return b / b.sum(axis=1, keepdims=True)


__all__ = ["HandoverTracker", "HandoverBelief", "NOISE", "OTHER"]
