"""The hidden-order kitchens: where each chef signals, waits and works, and walking on the floor.

Every testbed layout (``src/mesh/env/layouts/signal_*.layout``) has one pot, onion dispensers on
the left, tomato dispensers on the right, and hidden orders seen by chef 1 (``hidden_orders``): chef
0 is the cook (the robot's seat), chef 1 the seer who plates and serves (the partner's seat). The
two *signal cells* are the bottom corners of the partner's floor, mirror images of each other,
which no path between the partner's work cells crosses: standing on one is a deliberate act.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from mesh.env.layout import DISH_DISP, ONION_DISP, SERVE, TOMATO_DISP, Layout, load_layout
from mesh.env.state import N_ACTIONS, STAY
from mesh.errors import MeshError

LAYOUTS = ("signal_split", "signal_corridor", "signal_ring", "signal_room")
COOK, SEER = 0, 1  # the robot cooks in chef 0's seat; the partner sees the orders in chef 1's
KINDS = ("onion", "tomato")
INTERACT = 5


class UnknownKitchenError(MeshError):
    """A layout that is not one of the hidden-order kitchens."""


@dataclass(frozen=True)
class Kitchen:
    """A hidden-order layout and the cells its scripted chefs use."""

    layout: Layout
    signal_cells: tuple[int, int]  # left (index 0), right (index 1)
    partner_home: int  # where a partner waits when it does not wait on its signal cell
    cook_wait: int  # where the cook waits while the soup cooks
    pot: int
    dispensers: tuple[int, int]  # onion, tomato: the nearest to the pot of each kind
    dish: int
    serve: int
    dist: np.ndarray  # (cells, cells) walking steps from a cell to a floor cell (large: unreachable)


def _floor_distances(lay: Layout) -> np.ndarray:
    """Steps from every cell to every floor cell, by breadth-first search over the layout's moves."""
    n = lay.n_cells
    walk = lay.walkable
    big = 10_000
    dist = np.full((n, n), big, np.int64)
    succ = [[int(lay.move_to[c * 4 + a]) for a in range(4)] for c in range(n)]
    for src in range(n):
        if not walk[src]:
            continue
        dist[src, src] = 0
        frontier = [src]
        while frontier:
            nxt = []
            for c in frontier:
                for d in succ[c]:
                    if dist[src, d] > dist[src, c] + 1:
                        dist[src, d] = dist[src, c] + 1
                        nxt.append(d)
            frontier = nxt
    return dist  # dist[a, b]: from a to b (moves are symmetric on a grid)


@cache
def kitchen(name: str) -> Kitchen:
    """The :class:`Kitchen` of a testbed layout (one sentence naming the kitchens otherwise)."""
    if name not in LAYOUTS:
        raise UnknownKitchenError(f"unknown hidden-order kitchen '{name}'; known: {', '.join(LAYOUTS)}.")
    lay = load_layout(name)
    h, w = lay.height, lay.width
    cell = lay.cell
    seer_start = lay.start_cells[SEER]
    row = lay.xy(seer_start)[1]
    floor_row = [x for x in range(w) if lay.walkable[cell(x, row)]]
    signal = (cell(floor_row[0], row), cell(floor_row[-1], row))
    cook_start = lay.start_cells[COOK]
    pot = int(lay.pot_cells[0])
    cost = lay.interact_cost

    def nearest(code: int) -> int:
        cells = lay.cells_of(code)
        return int(cells[np.argmin([cost[cook_start * 4, c] for c in cells])])

    # The cook waits beside its start cell when the pot's only access is where the partner scoops.
    partner_pot_access = [c for c in range(lay.n_cells) if any(cost[c * 4 + o, pot] == 1 for o in range(4))]
    cook_wait = cook_start
    if cook_start in partner_pot_access and lay.xy(pot)[1] < lay.xy(cook_start)[1]:
        cook_wait = cook_start - 1
    del h
    return Kitchen(lay, signal, seer_start, cook_wait, pot, (nearest(ONION_DISP), nearest(TOMATO_DISP)),
                   int(lay.cells_of(DISH_DISP)[0]), int(lay.cells_of(SERVE)[0]), _floor_distances(lay))


def step_towards(k: Kitchen, pos: int, ori: int, other: int, target: int, interact: bool) -> int:
    """The action that brings a chef at ``pos`` (facing ``ori``) nearer to ``target``: to interact
    with it (``interact``) or to stand on it; STAY when there; the other chef's cell blocks."""
    lay = k.layout
    if interact:
        cost = lay.interact_cost
        if cost[pos * 4 + ori, target] == 1:
            return INTERACT
        here = int(cost[pos * 4 + ori, target])
        best, best_cost = STAY, here
        for a in range(4):
            nxt = int(lay.move_to[pos * 4 + a])
            if nxt == other:
                nxt = pos
            c = int(cost[nxt * 4 + a, target])
            if c < best_cost:
                best, best_cost = a, c
        if best == STAY:  # only turning helps (a wall in front): face the target
            for a in range(4):
                if int(cost[pos * 4 + a, target]) < here:
                    return a
        return best
    if pos == target:
        return STAY
    best, best_d = STAY, int(k.dist[pos, target])
    for a in range(4):
        nxt = int(lay.move_to[pos * 4 + a])
        if nxt == other:
            continue
        d = int(k.dist[nxt, target])
        if d < best_d:
            best, best_d = a, d
    return best


def pot_contents(k: Kitchen, state, g: int) -> tuple[int, int, int]:
    """(onions, tomatoes, tick) in the kitchen's pot in game g (tick -1: not cooking)."""
    if int(state.obj[g, k.pot]) == 0:
        return 0, 0, -1
    a, b, t = (int(v) for v in state.soup[g, k.pot])
    return a, b, t


def pot_ready(k: Kitchen, state, g: int) -> bool:
    a, b, t = pot_contents(k, state, g)
    return t >= 0 and t >= int(k.layout.cook_time[a, b])


__all__ = ["LAYOUTS", "COOK", "SEER", "KINDS", "Kitchen", "kitchen", "step_towards", "pot_contents",
           "pot_ready", "UnknownKitchenError", "N_ACTIONS"]
