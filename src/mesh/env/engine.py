"""The batched Overcooked engine: reset and step N games at once, with events and rewards."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesh.env.events import Events
from mesh.env.kernels import RULES_2019, RULES_NEW, check_actions, step_kernel
from mesh.env.layout import Layout, load_layout
from mesh.env.state import GameState
from mesh.errors import ActionError

RULES = {"2019": RULES_2019, "new": RULES_NEW}


@dataclass
class StepResult:
    """What one step returns: the sparse reward per game (soup values) and the events."""

    reward: np.ndarray  # (N,) float32
    events: Events


class Engine:
    """Overcooked dynamics for one layout, over batches of games.

    ``rules="2019"`` (default) is what the 2019 human trials were recorded under: cooking starts by
    itself at the third ingredient. ``rules="new"`` is current overcooked-ai: an empty-handed
    interact on a non-empty idle pot starts cooking. The engine has no horizon; wrappers add one.
    """

    def __init__(self, layout: Layout | str, rules: str = "2019"):
        self.layout = load_layout(layout) if isinstance(layout, str) else layout
        if rules not in RULES:
            raise ValueError(f"unknown rules {rules!r}; choose '2019' or 'new'")
        self.rules = rules
        self._rules_code = RULES[rules]
        lay = self.layout
        self._terrain = lay.terrain
        self._facing = lay.facing
        self._move_to = lay.move_to
        self._pots = lay.pot_cells
        self._counters = lay.counter_cells
        self._value = lay.soup_value
        self._cook_time = lay.cook_time
        self._buffers: dict[int, StepResult] = {}

    @property
    def n_cells(self) -> int:
        return self.layout.n_cells

    def reset(self, n: int = 1) -> GameState:
        """N games at the layout's start: chefs on their start cells facing north, nothing anywhere."""
        state = GameState.empty(n, self.n_cells)
        state.pos[:, 0] = self.layout.start_cells[0]
        state.pos[:, 1] = self.layout.start_cells[1]
        return state

    def _result(self, n: int, out: StepResult | None) -> StepResult:
        if out is not None:
            return out
        res = self._buffers.get(n)
        if res is None:
            res = StepResult(np.zeros(n, np.float32), Events.empty(n))
            self._buffers[n] = res
        return res

    def step(self, state: GameState, actions, out: StepResult | None = None, check: bool = True) -> StepResult:
        """Advance every game of ``state`` by one joint action, in place.

        ``actions`` has shape (N, 2) with values 0..5 (up, down, right, left, stay, interact).
        The returned arrays are reused by the next call of the same batch size unless ``out`` is
        given: copy them to keep them.
        """
        acts = np.asarray(actions)
        n = state.n
        if check:
            if acts.shape != (n, 2):
                raise ActionError(f"actions must have shape ({n}, 2), got {acts.shape}.")
            if acts.dtype.kind not in "iu":
                raise ActionError(f"actions must be integers 0..5, got dtype {acts.dtype}.")
            bad = check_actions(acts)
            if bad >= 0:
                g, p = divmod(int(bad), 2)
                raise ActionError(f"action {int(acts.ravel()[bad])} for player {p} in game {g} is out of "
                                  f"range; actions are 0..5.")
        res = self._result(n, out)
        step_kernel(
            state.pos, state.ori, state.held, state.held_soup, state.obj, state.soup, state.t, acts,
            self._terrain, self._facing, self._move_to, self._pots, self._counters, self._value,
            self._cook_time, self._rules_code, res.reward, res.events.code, res.events.cell,
            res.events.flags,
        )
        return res
