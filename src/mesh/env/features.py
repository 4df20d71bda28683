"""Per-player observations, computed batched for both players' perspectives.

Two encodings (documented feature by feature in docs/observations.md):

* :func:`featurize` — 96 numbers per player, after Carroll et al.'s hand-made state features:
  for each chef, its own 46 features, then its partner's 46, then the partner's position relative
  to it (dx, dy) and its own absolute position (x, y).
* :func:`lossless` — a (H, W, 26) grid of channels per player (own/partner location and facing,
  terrain, objects, pot contents, cook time, urgency).

Written by hand in numba: the "closest object" features need path costs to moving objects every
step, which we read from per-layout tables (``Layout.interact_cost``) instead of running a planner.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mesh.env.layout import (
    COUNTER,
    DIRECTIONS,
    DISH_DISP,
    FLOOR,
    ONION_DISP,
    POT,
    SERVE,
    TOMATO_DISP,
    Layout,
)
from mesh.env.state import GameState

N_PLAYER_FEATURES = 46
N_FEATURES = 2 * N_PLAYER_FEATURES + 4
N_LOSSLESS_CHANNELS = 26
_BIG = np.int32(1 << 30)

# Categories of the "closest" features and the held object that zeroes each.
CAT_ONION, CAT_TOMATO, CAT_DISH, CAT_SOUP, CAT_SERVE, CAT_EMPTY_COUNTER = range(6)


def player_feature_names() -> list[str]:
    """Names of the 46 per-chef features, in order."""
    names = [f"ori_{d}" for d in ("north", "south", "east", "west")]
    names += [f"held_{o}" for o in ("onion", "soup", "dish", "tomato")]
    for cat in ("onion", "tomato", "dish", "soup"):
        names += [f"closest_{cat}_dx", f"closest_{cat}_dy"]
        if cat == "soup":
            names += ["closest_soup_n_onions", "closest_soup_n_tomatoes"]
    names += ["closest_serving_dx", "closest_serving_dy", "closest_empty_counter_dx", "closest_empty_counter_dy"]
    for k in range(2):
        names += [f"pot{k}_{f}" for f in ("exists", "is_empty", "is_full", "is_cooking", "is_ready",
                                          "n_onions", "n_tomatoes", "cook_time_remaining", "dx", "dy")]
    names += [f"wall_{d}" for d in ("north", "south", "east", "west")]
    assert len(names) == N_PLAYER_FEATURES
    return names


def feature_names() -> list[str]:
    """Names of the 96 features of one player's observation."""
    own = player_feature_names()
    return ([f"self_{n}" for n in own] + [f"partner_{n}" for n in own]
            + ["partner_rel_x", "partner_rel_y", "self_x", "self_y"])


class FeatureTables:
    """Static per-layout tables for :func:`featurize` (built once per layout and cached)."""

    def __init__(self, layout: Layout):
        self.layout = layout
        n_poses = layout.n_cells * 4
        cost = layout.interact_cost
        self.cost = cost.astype(np.int32)
        self.static_cell = np.full((n_poses, 6), -1, np.int32)
        self.static_cost = np.full((n_poses, 6), _BIG, np.int32)
        statics = {CAT_ONION: ONION_DISP, CAT_TOMATO: TOMATO_DISP, CAT_DISH: DISH_DISP, CAT_SERVE: SERVE}
        for cat, code in statics.items():
            cells = layout.cells_of(code)
            if len(cells) == 0:
                continue
            sub = cost[:, cells]
            best = np.argmin(sub, axis=1)  # first minimum = lowest cell index (cells are sorted)
            self.static_cell[:, cat] = cells[best]
            self.static_cost[:, cat] = sub[np.arange(n_poses), best]
        self.counters = layout.counter_cells
        self.pot_order = layout.pot_order
        self.terrain = layout.terrain
        self.facing = layout.facing
        self.width = layout.width


_TABLES: dict[int, FeatureTables] = {}


def tables_for(layout: Layout) -> FeatureTables:
    key = id(layout)
    tab = _TABLES.get(key)
    if tab is None or tab.layout is not layout:
        tab = FeatureTables(layout)
        _TABLES[key] = tab
    return tab


@njit(cache=True)
def _player_features(out, base, g, i, pos, ori, held, held_soup, obj, soup, cost, static_cell, static_cost,
                     counters, pot_order, terrain, facing, width, cook_time, rules, best_cell, best_cost):
    c0 = pos[g, i]
    pose = c0 * 4 + ori[g, i]
    px = c0 % width
    py = c0 // width
    out[base + ori[g, i]] = 1.0
    h = held[g, i]
    # held one-hot in the order onion, soup, dish, tomato
    if h == 1:
        out[base + 4] = 1.0
    elif h == 4:
        out[base + 5] = 1.0
    elif h == 3:
        out[base + 6] = 1.0
    elif h == 2:
        out[base + 7] = 1.0
    for k in range(6):
        best_cell[k] = static_cell[pose, k]
        best_cost[k] = static_cost[pose, k]
    for k in range(counters.shape[0]):
        c = counters[k]
        o = obj[g, c]
        if o == 0:
            cat = 5
        elif o == 1:
            cat = 0
        elif o == 2:
            cat = 1
        elif o == 3:
            cat = 2
        else:
            cat = 3
        cc = cost[pose, c]
        if cc < best_cost[cat] or (cc == best_cost[cat] and c < best_cell[cat]):
            best_cost[cat] = cc
            best_cell[cat] = c
    # onion, tomato, dish, soup(+2), serving, empty counter
    held_cat = -1
    if h == 1:
        held_cat = 0
    elif h == 2:
        held_cat = 1
    elif h == 3:
        held_cat = 2
    elif h == 4:
        held_cat = 3
    slot = base + 8
    for cat in range(6):
        bc = best_cell[cat]
        if cat != held_cat and bc >= 0:
            out[slot] = (bc % width) - px
            out[slot + 1] = (bc // width) - py
        slot += 2
        if cat == 3:
            if h == 4:
                out[slot] = held_soup[g, i, 0]
                out[slot + 1] = held_soup[g, i, 1]
            elif bc >= 0:
                out[slot] = soup[g, bc, 0]
                out[slot + 1] = soup[g, bc, 1]
            slot += 2
    # two closest pots (slot = base + 22)
    for k in range(2):
        pc = pot_order[pose, k]
        if pc >= 0:
            out[slot] = 1.0
            if obj[g, pc] != 4:
                out[slot + 1] = 1.0
            else:
                n_on = soup[g, pc, 0]
                n_tom = soup[g, pc, 1]
                tick = soup[g, pc, 2]
                ct = cook_time[n_on, n_tom]
                if n_on + n_tom == 3:
                    out[slot + 2] = 1.0
                ready = tick >= ct and tick >= 0 and (rules == 1 or n_on + n_tom == 3)
                if tick >= 0 and not ready:
                    out[slot + 3] = 1.0
                    out[slot + 7] = ct - tick
                if ready:
                    out[slot + 4] = 1.0
                out[slot + 5] = n_on
                out[slot + 6] = n_tom
            out[slot + 8] = (pc % width) - px
            out[slot + 9] = (pc // width) - py
        slot += 10
    # walls (slot = base + 42)
    for d in range(4):
        nb = facing[c0 * 4 + d]
        if nb < 0 or terrain[nb] != 0:
            out[slot + d] = 1.0


@njit(cache=True)
def featurize_kernel(out, pos, ori, held, held_soup, obj, soup, cost, static_cell, static_cost, counters,
                     pot_order, terrain, facing, width, cook_time, rules):
    n = pos.shape[0]
    npf = 46
    own = np.zeros((2, npf), np.float32)
    best_cell = np.empty(6, np.int32)
    best_cost = np.empty(6, np.int32)
    for g in range(n):
        own[:] = 0.0
        for i in range(2):
            _player_features(own[i], 0, g, i, pos, ori, held, held_soup, obj, soup, cost, static_cell,
                             static_cost, counters, pot_order, terrain, facing, width, cook_time, rules,
                             best_cell, best_cost)
        for i in range(2):
            row = out[g, i]
            j = 1 - i
            for k in range(npf):
                row[k] = own[i, k]
                row[npf + k] = own[j, k]
            ci = pos[g, i]
            cj = pos[g, j]
            row[2 * npf] = (cj % width) - (ci % width)
            row[2 * npf + 1] = (cj // width) - (ci // width)
            row[2 * npf + 2] = ci % width
            row[2 * npf + 3] = ci // width


def featurize(layout: Layout, state: GameState, out: np.ndarray | None = None, rules: str = "2019") -> np.ndarray:
    """The 96-feature observation of both players of every game: float32 array (N, 2, 96)."""
    tab = tables_for(layout)
    if out is None:
        out = np.empty((state.n, 2, N_FEATURES), np.float32)
    featurize_kernel(out, state.pos, state.ori, state.held, state.held_soup, state.obj, state.soup, tab.cost,
                     tab.static_cell, tab.static_cost, tab.counters, tab.pot_order, tab.terrain, tab.facing,
                     tab.width, layout.cook_time, 0 if rules == "2019" else 1)
    return out


# ---- lossless grid encoding -------------------------------------------------------------------

LOSSLESS_CHANNELS = (
    "self_loc", "partner_loc",
    "self_ori_north", "self_ori_south", "self_ori_east", "self_ori_west",
    "partner_ori_north", "partner_ori_south", "partner_ori_east", "partner_ori_west",
    "pot", "counter", "onion_dispenser", "tomato_dispenser", "dish_dispenser", "serving",
    "onions_in_pot", "tomatoes_in_pot", "onions_in_soup", "tomatoes_in_soup", "soup_cook_time_remaining",
    "soup_done", "dishes", "onions", "tomatoes", "urgency",
)
assert len(LOSSLESS_CHANNELS) == N_LOSSLESS_CHANNELS


@njit(cache=True)
def lossless_kernel(out, pos, ori, held, held_soup, obj, soup, t, terrain, width, cook_time, horizon, rules):
    n = pos.shape[0]
    n_cells = terrain.shape[0]
    for g in range(n):
        for i in range(2):
            grid = out[g, i]
            grid[:] = 0
            for c in range(n_cells):
                x = c % width
                y = c // width
                tt = terrain[c]
                if tt == 5:
                    grid[y, x, 10] = 1
                elif tt == 1:
                    grid[y, x, 11] = 1
                elif tt == 2:
                    grid[y, x, 12] = 1
                elif tt == 3:
                    grid[y, x, 13] = 1
                elif tt == 4:
                    grid[y, x, 14] = 1
                elif tt == 6:
                    grid[y, x, 15] = 1
                o = obj[g, c]
                if o == 4:
                    n_on = soup[g, c, 0]
                    n_tom = soup[g, c, 1]
                    tick = soup[g, c, 2]
                    ct = cook_time[n_on, n_tom]
                    if tt == 5 and tick < 0:
                        grid[y, x, 16] = n_on
                        grid[y, x, 17] = n_tom
                    else:
                        grid[y, x, 18] = n_on
                        grid[y, x, 19] = n_tom
                        ready = tick >= ct and (rules == 1 or n_on + n_tom == 3)
                        if ready:
                            grid[y, x, 21] = 1
                        elif tick >= 0:
                            grid[y, x, 20] = ct - tick
                elif o == 3:
                    grid[y, x, 22] = 1
                elif o == 1:
                    grid[y, x, 23] = 1
                elif o == 2:
                    grid[y, x, 24] = 1
            for k in range(2):
                p = i if k == 0 else 1 - i
                c = pos[g, p]
                x = c % width
                y = c // width
                grid[y, x, k] = 1
                grid[y, x, 2 + 4 * k + ori[g, p]] = 1
                h = held[g, p]
                if h == 4:
                    grid[y, x, 18] = held_soup[g, p, 0]
                    grid[y, x, 19] = held_soup[g, p, 1]
                    grid[y, x, 21] = 1
                elif h == 3:
                    grid[y, x, 22] = 1
                elif h == 1:
                    grid[y, x, 23] = 1
                elif h == 2:
                    grid[y, x, 24] = 1
            if horizon > 0 and horizon - t[g] < 40:
                for c in range(n_cells):
                    grid[c // width, c % width, 25] = 1


def lossless(layout: Layout, state: GameState, horizon: int = 400, out: np.ndarray | None = None,
             rules: str = "2019") -> np.ndarray:
    """The lossless grid encoding of both players: float32 array (N, 2, H, W, 26).

    ``urgency`` is 1 everywhere in the last 40 steps before ``horizon`` (0 disables it).
    """
    if out is None:
        out = np.empty((state.n, 2, layout.height, layout.width, N_LOSSLESS_CHANNELS), np.float32)
    lossless_kernel(out, state.pos, state.ori, state.held, state.held_soup, state.obj, state.soup, state.t,
                    layout.terrain, layout.width, layout.cook_time, horizon, 0 if rules == "2019" else 1)
    return out


__all__ = ["featurize", "lossless", "feature_names", "player_feature_names", "N_FEATURES",
           "N_LOSSLESS_CHANNELS", "LOSSLESS_CHANNELS", "DIRECTIONS", "FLOOR", "COUNTER", "POT"]
