"""The handover kitchens: a wall of counters between the cook and the partner, two handover counters.

Every ``src/mesh/env/layouts/handover_*.layout`` is mirror-symmetric top to bottom. The cook (chef 0,
the robot's seat) has the onion dispensers on the left; the partner (chef 1) has the pots, dishes
and serving windows on the right. Between them stands a column of counters, the *divider*, whose
top and bottom ends are the two *handover counters* (index 0 top, 1 bottom). A partner takes onions
only from its own handover counter (its class: :mod:`mesh.experiments.hidden.handover.partners`);
once it has taken one, nothing on the board says which counter that was.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from mesh.env.layout import COUNTER, DISH_DISP, ONION_DISP, POT, SERVE, Layout, load_layout
from mesh.experiments.hidden.kitchens import UnknownKitchenError, _floor_distances

LAYOUTS = ("handover_wall", "handover_tall", "handover_wide", "handover_corners")
COOK, PARTNER = 0, 1


@dataclass(frozen=True)
class HandoverKitchen:
    """A handover layout and the cells its scripted chefs use."""

    layout: Layout
    handover: tuple[int, int]  # the top (index 0) and bottom (index 1) ends of the divider
    divider: tuple[int, ...]  # every counter between the two sides (the handover counters among them)
    discard: tuple[int, ...]  # the partner's own counters, in the order it puts unwanted onions there
    home: int  # the partner's start cell, on the axis of symmetry
    pots: tuple[int, ...]  # top first: the order the partner fills them in
    dishes: tuple[int, ...]
    serves: tuple[int, ...]
    onions: tuple[int, ...]
    dist: np.ndarray  # (cells, cells) walking steps between floor cells (large: unreachable)

    @property
    def cook_wait(self) -> int:
        """Where the cook stands when it has nothing to do: its start cell."""
        return int(self.layout.start_cells[COOK])


def _side_of(lay: Layout, dist: np.ndarray, target: int, chef: int) -> bool:
    """Whether chef ``chef`` (from its start cell) can interact with ``target``."""
    start = lay.start_cells[chef]
    cost = lay.interact_cost
    return bool(cost[start * 4, target] < 1000)


@cache
def kitchen(name: str) -> HandoverKitchen:
    """The :class:`HandoverKitchen` of a handover layout (one sentence naming the kitchens otherwise)."""
    if name not in LAYOUTS:
        raise UnknownKitchenError(f"unknown handover kitchen '{name}'; known: {', '.join(LAYOUTS)}.")
    lay = load_layout(name)
    dist = _floor_distances(lay)
    counters = [int(c) for c in lay.cells_of(COUNTER)]
    both = [c for c in counters if _side_of(lay, dist, c, COOK) and _side_of(lay, dist, c, PARTNER)]
    both.sort(key=lambda c: lay.xy(c)[1])
    own = [c for c in counters if c not in both and _side_of(lay, dist, c, PARTNER)]
    home = int(lay.start_cells[PARTNER])
    own.sort(key=lambda c: (int(lay.interact_cost[home * 4, c]), lay.xy(c)[1], c))

    def of(code: int) -> tuple[int, ...]:
        return tuple(sorted((int(c) for c in lay.cells_of(code)), key=lambda c: (lay.xy(c)[1], lay.xy(c)[0])))

    return HandoverKitchen(lay, (both[0], both[-1]), tuple(both), tuple(own), home, of(POT), of(DISH_DISP),
                           of(SERVE), of(ONION_DISP), dist)


def nearest(k: HandoverKitchen, pos: int, ori: int, targets) -> int:
    """The target cell cheapest to interact with from ``pos`` facing ``ori`` (ties: the first)."""
    cost = k.layout.interact_cost
    return int(min(targets, key=lambda c: int(cost[pos * 4 + ori, c])))


__all__ = ["LAYOUTS", "COOK", "PARTNER", "HandoverKitchen", "kitchen", "nearest"]
