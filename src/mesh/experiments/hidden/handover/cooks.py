"""Scripted cooks for the handover kitchens: what each way of reading the partner is worth.

The cook (chef 0) fetches an onion and puts it on a handover counter; which one is the whole game,
since the partner takes onions from its own counter only and clears the others away. Rules
(``mode``): ``matched:<c>`` always counter c (the best response to class c; against the other, the
*wrong* one); ``top`` / ``bottom``; ``coin`` (a fair coin per onion: the best a rule that reads the
board alone can do, since the board forgets); ``adaptive`` (:class:`HandoverBelief`'s likelier class,
a coin while it is even) and ``permuted`` (the other class); ``oracle:<t>`` (a coin until step t,
then the partner's true class, read from ``partner.game_labels``).
"""

from __future__ import annotations

import numpy as np

from mesh.env.agent import Agent
from mesh.env.events import EV_PLACE_ONION_COUNTER
from mesh.env.layout import Layout
from mesh.env.state import NOTHING, ONION, STAY, GameState
from mesh.experiments.hidden.cooks import ReadingCook, UnknownCookError
from mesh.experiments.hidden.handover.belief import HandoverBelief
from mesh.experiments.hidden.handover.kitchens import HandoverKitchen, kitchen, nearest
from mesh.experiments.hidden.handover.partners import CLASSES
from mesh.experiments.hidden.kitchens import step_towards

MODES = ("matched:<c>", "top", "bottom", "coin", "adaptive", "permuted", "oracle:<t>")


class HandoverCook(ReadingCook):
    """The scripted handover cook; see the module docstring."""

    name = "handover-cook"
    _memory = "_target"

    def __init__(self, mode: str, seed: int | None = None):
        super().__init__(seed)
        kind, _, arg = mode.partition(":")
        self.fixed_label, self.reveal_at = None, None
        if kind == "matched" and arg.isdigit() and int(arg) < len(CLASSES):
            self.fixed_label = int(arg)
        elif kind in ("top", "bottom") and not arg:
            self.fixed_label = 0 if kind == "top" else 1
        elif kind == "oracle" and arg.isdigit():
            self.reveal_at = int(arg)
        elif kind not in ("coin", "adaptive", "permuted") or arg:
            raise UnknownCookError(f"unknown cook '{mode}'; known: {', '.join(MODES)} (c in 0..{len(CLASSES) - 1}).")
        self.mode = kind
        self.name = f"handover-cook:{mode}"
        self.partner: Agent | None = None

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self.k: HandoverKitchen = kitchen(layout.name)
        self.belief = HandoverBelief(self.k)
        self.belief.reset(self.n)
        self._target = np.full(self.n, -1, np.int64)  # the handover counter of the onion in hand
        self._state: GameState | None = None
        self._t = 0

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        self._state = state
        out = np.array([self._act_one(state, g) for g in range(state.n)], np.int64)
        self._t += 1
        return out

    def _act_one(self, state: GameState, g: int) -> int:
        k, i = self.k, int(self.index[g])
        pos, ori, other = int(state.pos[g, i]), int(state.ori[g, i]), int(state.pos[g, 1 - i])
        held = int(state.held[g, i])
        if held == NOTHING:
            self._target[g] = -1
            return step_towards(k, pos, ori, other, nearest(k, pos, ori, k.onions), interact=True)
        if held != ONION:
            return STAY
        label = self._label(g)
        if self._target[g] < 0:
            self._target[g] = int(self.rng.integers(0, 2)) if label is None else label
        counter = k.handover[int(self._target[g])]
        if label is None and int(state.obj[g, counter]) != NOTHING:  # a guess takes a free counter
            free = [j for j, c in enumerate(k.handover) if int(state.obj[g, c]) == NOTHING]
            if free:
                self._target[g] = free[0]
                counter = k.handover[free[0]]
        if int(state.obj[g, counter]) != NOTHING and k.layout.interact_cost[pos * 4 + ori, counter] == 1:
            return STAY  # the counter is taken: wait for the partner to clear it
        return step_towards(k, pos, ori, other, counter, interact=True)

    def observe(self, joint_actions: np.ndarray, result) -> None:
        if self._state is not None:
            self.belief.update(self._state, result)
        placed = result.events.code[np.arange(self.n), self.index] == EV_PLACE_ONION_COUNTER
        self._target[placed] = -1


__all__ = ["HandoverCook", "MODES"]
