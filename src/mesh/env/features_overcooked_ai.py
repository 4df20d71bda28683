"""overcooked-ai's ``featurize_state`` as a batched kernel: ``featurize(..., spec="overcooked_ai")``.

It reproduces ``OvercookedGridworld.featurize_state(state, mlam)`` with the medium-level action
manager human_aware_rl builds (``NO_COUNTERS_PARAMS``: its motion planner has no counter goals),
value for value; docs/observations.md lists how it differs from the default 96 features. What
that planner implies, and what this module therefore computes:

* a "closest" search only ever finds fixed tiles (dispensers, serving windows, pots): a counter
  is never a motion goal, so objects lying on counters and empty counters are never found
  (``closest_soup`` and ``closest_empty_counter`` are always (0, 0), the counter-soup counts 0);
* path costs are the planner's (moves and turns on (cell, facing) poses, the other chef ignored,
  plus the interact), i.e. ``Layout.interact_cost``; a tile no path reaches is not a candidate,
  so it gives (0, 0) and a pot block of zeros (``exists`` 0);
* ties go to the first tile in the planner's list order, which is row-major: the lowest cell;
* pot flags follow overcooked-ai's soup: ready once cooking with tick >= the recipe's cook time,
  ``is_full`` for any soup that cooks or is ready and for an idle soup of 3 items,
  ``cook_time`` = max(0, cook time - tick) once cooking, else 0.

Everything but the held object and the pots' contents depends on the chef's pose alone, so the
kernel copies a per-pose row of 46 values and fills in the rest; the ``rules`` argument of
:func:`featurize` does not enter (the state alone decides, as in overcooked-ai).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mesh.env.layout import DISH_DISP, FLOOR, ONION_DISP, POT, SERVE, TOMATO_DISP, UNREACHABLE, Layout

N_PLAYER_FEATURES = 46


class OvercookedAITables:
    """Per-layout tables of the overcooked-ai features: one static row and the two pots per pose."""

    def __init__(self, layout: Layout):
        self.layout = layout
        n_poses = layout.n_cells * 4
        cost = layout.interact_cost
        width = layout.width
        cell_x = np.arange(layout.n_cells) % width
        cell_y = np.arange(layout.n_cells) // width
        static = np.zeros((n_poses, N_PLAYER_FEATURES), np.float32)
        pots = np.full((n_poses, 2), -1, np.int32)
        targets = {8: ONION_DISP, 10: TOMATO_DISP, 12: DISH_DISP, 18: SERVE}
        pot_cells = layout.cells_of(POT)
        for pose in range(n_poses):
            c = pose // 4
            if layout.terrain[c] != FLOOR:
                continue  # no chef stands there
            x, y = int(cell_x[c]), int(cell_y[c])
            static[pose, pose % 4] = 1.0
            for slot, code in targets.items():
                best = self._closest(cost[pose], layout.cells_of(code))
                if best >= 0:
                    static[pose, slot] = cell_x[best] - x
                    static[pose, slot + 1] = cell_y[best] - y
            ranked = sorted((int(cost[pose, p]), int(p)) for p in pot_cells if cost[pose, p] < UNREACHABLE)
            for k, (_, p) in enumerate(ranked[:2]):
                pots[pose, k] = p
                base = 22 + 10 * k
                static[pose, base] = 1.0
                static[pose, base + 8] = cell_x[p] - x
                static[pose, base + 9] = cell_y[p] - y
            for d in range(4):
                nb = layout.facing[c * 4 + d]
                if nb < 0 or layout.terrain[nb] != FLOOR:
                    static[pose, 42 + d] = 1.0
        self.static = static
        self.pots = pots
        self.cell_x = cell_x.astype(np.int32)
        self.cell_y = cell_y.astype(np.int32)

    @staticmethod
    def _closest(costs: np.ndarray, cells: np.ndarray) -> int:
        """The reachable cell of ``cells`` with the lowest cost, the lowest cell on ties; -1 if none."""
        best, best_cost = -1, UNREACHABLE
        for c in cells:  # ascending cell order: a strict < keeps the first of equal costs
            if costs[c] < best_cost:
                best, best_cost = int(c), int(costs[c])
        return best


# Slot (within the 4 held features: onion, soup, dish, tomato) of each held object code, and the
# first of the two "closest" slots that holding it zeroes (-1: none; a held soup's are already 0).
_HELD_SLOT = np.array([-1, 0, 3, 2, 1], np.int64)
_HELD_CLOSEST = np.array([-1, 8, 10, 12, -1], np.int64)


@njit(cache=True)
def overcooked_ai_kernel(out, pos, ori, held, held_soup, obj, soup, static, pots, cell_x, cell_y, cook_time,
                         held_slot, held_closest):
    """Fill out[g, i] (96 float32) for every game g and chef i; every slot is written."""
    n = pos.shape[0]
    for g in range(n):
        for i in range(2):
            pose = pos[g, i] * 4 + ori[g, i]
            row = out[g, i]
            for k in range(46):
                row[k] = static[pose, k]
            h = held[g, i]
            if h > 0:
                row[4 + held_slot[h]] = 1.0
                hc = held_closest[h]
                if hc >= 0:
                    row[hc] = 0.0
                    row[hc + 1] = 0.0
                if h == 4:
                    row[16] = held_soup[g, i, 0]
                    row[17] = held_soup[g, i, 1]
            for k in range(2):
                pc = pots[pose, k]
                if pc < 0 or obj[g, pc] != 4:
                    if pc >= 0:
                        row[22 + 10 * k + 1] = 1.0  # is_empty
                    continue
                base = 22 + 10 * k
                n_on = soup[g, pc, 0]
                n_tom = soup[g, pc, 1]
                tick = soup[g, pc, 2]
                ctime = cook_time[n_on, n_tom]
                cooking_or_ready = tick >= 0
                ready = cooking_or_ready and tick >= ctime
                if cooking_or_ready or n_on + n_tom == 3:
                    row[base + 2] = 1.0
                if cooking_or_ready and not ready:
                    row[base + 3] = 1.0
                if ready:
                    row[base + 4] = 1.0
                row[base + 5] = n_on
                row[base + 6] = n_tom
                if cooking_or_ready and ctime > tick:
                    row[base + 7] = ctime - tick
        for i in range(2):
            mine = out[g, i]
            other = out[g, 1 - i]
            for k in range(46):
                other[46 + k] = mine[k]
            ci = pos[g, i]
            cj = pos[g, 1 - i]
            mine[92] = cell_x[cj] - cell_x[ci]
            mine[93] = cell_y[cj] - cell_y[ci]
            mine[94] = cell_x[ci]
            mine[95] = cell_y[ci]


def featurize_overcooked_ai(layout: Layout, state, out: np.ndarray, tables: OvercookedAITables) -> np.ndarray:
    """Fill ``out`` (N, 2, 96) with overcooked-ai's ``featurize_state`` of both chefs of every game."""
    overcooked_ai_kernel(out, state.pos, state.ori, state.held, state.held_soup, state.obj, state.soup,
                         tables.static, tables.pots, tables.cell_x, tables.cell_y, layout.cook_time,
                         _HELD_SLOT, _HELD_CLOSEST)
    return out
