"""Scripted cooks for the hidden-order kitchens: what each way of reading the partner is worth.

The cook (chef 0) fetches three of one ingredient and fills the pot; which one is the whole game,
since a wrong soup pays nothing. It reads the partner only through the board: the signal cell the
partner stood on since the last soup was served. Rules (``mode``):

* ``matched:<c>``: waits for the signal and reads it with class c's convention (the best response
  to class c; against the other class, the *wrong* response);
* ``onion`` / ``tomato`` / ``coin``: never waits, always the same ingredient or a fair coin per soup
  (the best a rule that reads the board alone can do: pooled over classes the signal says nothing);
* ``adaptive``: a belief over the classes, updated after every served soup from what the signal was,
  what was cooked and whether it paid (a wrong soup means the other order), reading the signal with
  the more likely class (a coin while the belief is even); ``permuted``: the same belief with the
  classes swapped (a control: the belief must point the right way);
* ``oracle:<t>``: a coin until step t, then the partner's true class (read from the partner agent
  the caller gives as ``partner``: its ``game_labels``).

``beliefs()`` returns the belief (N, 2) for the identification curves.
"""

from __future__ import annotations

import numpy as np

from mesh.env.agent import Agent
from mesh.env.events import EV_PICKUP_SOUP_POT
from mesh.env.layout import Layout
from mesh.env.state import N_ACTIONS, NOTHING, ONION, STAY, TOMATO, GameState
from mesh.errors import MeshError
from mesh.experiments.hidden.belief import ConventionBelief, decode
from mesh.experiments.hidden.kitchens import Kitchen, kitchen, pot_contents, step_towards
from mesh.experiments.hidden.partners import CLASSES

MODES = ("matched:<c>", "onion", "tomato", "coin", "adaptive", "permuted", "oracle:<t>")


class UnknownCookError(MeshError):
    """A cook mode that is not one of :data:`MODES`."""


class ReadingCook(Agent):
    """What the scripted cooks of both families share: the class each game's cook plays (a fixed
    one, the oracle's revealed one, or the belief's likelier one, permuted or not; None while it
    guesses), the belief for the identification curves and a side-effect-free :meth:`action_probs`.
    A subclass sets ``mode``, ``fixed_label``, ``reveal_at``, ``partner``, ``belief``, ``_t`` and
    ``_act_one``, and names in ``_memory`` the per-game array its acting changes."""

    _memory = ""

    def beliefs(self) -> np.ndarray:
        return self.belief.probs()

    def choice(self) -> np.ndarray:
        """(N,) the class the cook plays now (-1 where it guesses)."""
        return np.array([-1 if (c := self._label(g)) is None else c for g in range(self.n)], np.int64)

    def _label(self, g: int) -> int | None:
        """The class the cook plays in game g (None: it guesses)."""
        if self.fixed_label is not None:
            return self.fixed_label
        if self.mode == "oracle":
            if self.partner is None or self._t < self.reveal_at:
                return None
            return int(self.partner.game_labels[g])
        if self.mode in ("adaptive", "permuted"):
            lb = self.belief.log_belief[g]
            if abs(lb[0] - lb[1]) < 1e-9:
                return None
            best = int(np.argmax(lb))
            return 1 - best if self.mode == "permuted" else best
        return None

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        """The action :meth:`act` would take now, as a one-hot row per game (the cook is deterministic
        given its random stream, which this leaves where it was)."""
        memory, rng = getattr(self, self._memory).copy(), self.rng.bit_generator.state
        try:
            picks = [self._act_one(state, g) for g in range(state.n)]
        finally:
            setattr(self, self._memory, memory)
            self.rng.bit_generator.state = rng
        out = np.zeros((state.n, N_ACTIONS))
        out[np.arange(state.n), picks] = 1.0
        return out


class SignalCook(ReadingCook):
    """The scripted cook; see the module docstring."""

    name = "signal-cook"
    _memory = "_kind"

    def __init__(self, mode: str, seed: int | None = None):
        super().__init__(seed)
        kind, _, arg = mode.partition(":")
        self.reveal_at = None
        self.fixed_label = None
        if kind == "matched" and arg.isdigit() and int(arg) < len(CLASSES):
            self.fixed_label = int(arg)
        elif kind == "oracle" and arg.isdigit():
            self.reveal_at = int(arg)
        elif kind not in ("onion", "tomato", "coin", "adaptive", "permuted") or arg:
            raise UnknownCookError(f"unknown cook '{mode}'; known: {', '.join(MODES)} (c in 0..{len(CLASSES) - 1}).")
        self.mode = kind
        self.name = f"signal-cook:{mode}"
        self.partner: Agent | None = None  # the oracle reads the partners' true classes from it

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self.k: Kitchen = kitchen(layout.name)
        self.belief = ConventionBelief(self.k)
        self.belief.reset(self.n)
        self._kind = np.full(self.n, -1, np.int64)  # the ingredient of the current soup
        self._state: GameState | None = None
        self._t = 0

    def _choose(self, g: int, held: int) -> int | None:
        """The ingredient (0 onion, 1 tomato) of a new soup in game g, or None to wait for a signal;
        a guess takes the ingredient the cook already holds."""
        if self.mode in ("onion", "tomato"):
            return 0 if self.mode == "onion" else 1
        label = self._label(g)
        signal = int(self.belief.signal[g])
        if self.mode in ("adaptive", "permuted") and signal < 0:
            return None  # wait for the signal even to guess: (signal, soup, paid) is the evidence
        if label is None:
            if held in (ONION, TOMATO):
                return 0 if held == ONION else 1
            return int(self.rng.integers(0, 2))
        if signal < 0:
            return None
        return decode(label, signal)

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        self._state = state  # stepped in place: the state after the step when observe() runs
        out = np.empty(state.n, np.int64)
        for g in range(state.n):
            out[g] = self._act_one(state, g)
        self._t += 1
        return out

    def _act_one(self, state: GameState, g: int) -> int:
        k, i = self.k, int(self.index[g])
        pos, ori, other = int(state.pos[g, i]), int(state.ori[g, i]), int(state.pos[g, 1 - i])
        a, b, tick = pot_contents(k, state, g)
        held = int(state.held[g, i])
        if a + b:
            self._kind[g] = 0 if a else 1
        if self._kind[g] < 0 and a + b == 0:
            choice = self._choose(g, held)
            if choice is None:
                return self._wait_or_drop(state, g, pos, ori, other, held)
            self._kind[g] = choice
        want = (ONION, TOMATO)[self._kind[g]]
        if tick >= 0 or a + b >= 3:  # cooking or cooked: wait out of the partner's way
            return self._wait_or_drop(state, g, pos, ori, other, held if held != want else NOTHING)
        if held == NOTHING:
            return step_towards(k, pos, ori, other, k.dispensers[int(self._kind[g])], interact=True)
        if held == want:
            return step_towards(k, pos, ori, other, k.pot, interact=True)
        return self._wait_or_drop(state, g, pos, ori, other, held)

    def _wait_or_drop(self, state: GameState, g: int, pos: int, ori: int, other: int, held: int) -> int:
        """Wait by the pot; first put down an ingredient no soup will take (on the nearest free counter)."""
        k = self.k
        if held == NOTHING:
            return step_towards(k, pos, ori, other, k.cook_wait, interact=False)
        free = k.layout.counter_cells[state.obj[g, k.layout.counter_cells] == NOTHING]
        if free.size == 0:
            return STAY
        costs = k.layout.interact_cost[pos * 4 + ori, free]
        return step_towards(k, pos, ori, other, int(free[int(np.argmin(costs))]), interact=True)

    def observe(self, joint_actions: np.ndarray, result) -> None:
        if self._state is not None:
            self.belief.update(self._state, result)
        self._kind[(result.events.code == EV_PICKUP_SOUP_POT).any(axis=1)] = -1  # the next soup is new


__all__ = ["ReadingCook", "SignalCook", "MODES", "decode", "UnknownCookError"]
