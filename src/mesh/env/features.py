"""Per-player observations, computed batched for both players' perspectives.

Two encodings (documented feature by feature in docs/observations.md):

* :func:`featurize` — 96 numbers per player, after Carroll et al.'s hand-made state features:
  for each chef, its own 46 features, then its partner's 46, then the partner's position relative
  to it (dx, dy) and its own absolute position (x, y).
* :func:`lossless` — a (H, W, 26) grid of channels per player (own/partner location and facing,
  terrain, objects, pot contents, cook time, urgency).

Written by hand in numba: the "closest object" features need path costs to moving objects every
step, which we read from per-layout tables (``Layout.interact_cost``) instead of running a planner.
Both kernels write every output value once per call (no zeroing pass): each chef's 46 own
features go straight into its row and its partner's, and the lossless grids start from a
per-layout terrain template, chef 1's being chef 0's with the own/partner channels exchanged.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mesh.env.features_overcooked_ai import OvercookedAITables, featurize_overcooked_ai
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
    """Static per-layout tables for :func:`featurize` (built once per layout and cached).

    "Closest" searches compare one int64 key per candidate, ``cost << 16 | cell``: its minimum is
    the lowest cost, ties broken by the lowest cell index. ``counter_key[pose, k]`` holds the keys
    of the counters, contiguous per pose; ``static_key[pose, cat]`` the best fixed tile (dispenser,
    serving window) of each category, ``_NO_KEY`` where the layout has none.
    """

    def __init__(self, layout: Layout):
        self.layout = layout
        n_poses = layout.n_cells * 4
        cost = layout.interact_cost.astype(np.int64)
        if layout.n_cells >= 1 << 16 or cost.max() >= 1 << 40:
            raise ValueError(f"layout '{layout.name}' is too large for the feature tables.")
        self.counters = layout.counter_cells
        self.counter_key = np.ascontiguousarray((cost[:, self.counters] << 16) | self.counters[None, :])
        self.static_key = np.full((n_poses, 6), _NO_KEY, np.int64)
        statics = {CAT_ONION: ONION_DISP, CAT_TOMATO: TOMATO_DISP, CAT_DISH: DISH_DISP, CAT_SERVE: SERVE}
        for cat, code in statics.items():
            cells = layout.cells_of(code)
            if len(cells) == 0:
                continue
            self.static_key[:, cat] = ((cost[:, cells] << 16) | cells[None, :]).min(axis=1)
        self.pot_order = layout.pot_order
        self.width = layout.width
        self.cell_x = (np.arange(layout.n_cells) % layout.width).astype(np.int32)
        self.cell_y = (np.arange(layout.n_cells) // layout.width).astype(np.int32)
        # Per pose: the 4 orientation one-hot values, then the 4 wall flags of its cell.
        pose_static = np.zeros((n_poses, 8), np.float32)
        for pose in range(n_poses):
            c = pose // 4
            pose_static[pose, pose % 4] = 1.0
            for d in range(4):
                nb = layout.facing[c * 4 + d]
                if nb < 0 or layout.terrain[nb] != FLOOR:
                    pose_static[pose, 4 + d] = 1.0
        self.pose_static = pose_static


_NO_KEY = np.int64(np.iinfo(np.int64).max)
_TABLES: dict[tuple[type, int], object] = {}


def _per_layout(cls, layout: Layout):
    """One ``cls(layout)`` per layout object (tables are built once, then reused every step)."""
    key = (cls, id(layout))
    tab = _TABLES.get(key)
    if tab is None or tab.layout is not layout:
        tab = cls(layout)
        _TABLES[key] = tab
    return tab


def tables_for(layout: Layout) -> FeatureTables:
    return _per_layout(FeatureTables, layout)


# Category of a counter's object (nothing, onion, tomato, dish, soup) and of a held object.
_OBJ_CAT = np.array([CAT_EMPTY_COUNTER, CAT_ONION, CAT_TOMATO, CAT_DISH, CAT_SOUP], np.int64)
_HELD_CAT = np.array([-1, CAT_ONION, CAT_TOMATO, CAT_DISH, CAT_SOUP], np.int64)
# Slot (within the 4 held features: onion, soup, dish, tomato) of each held object code.
_HELD_SLOT = np.array([-1, 0, 3, 2, 1], np.int64)


@njit(cache=True, inline="always")
def _put(out, g, i, k, v):
    """Write chef i's own feature k into its row and into its partner's row (after 46 own ones)."""
    out[g, i, k] = v
    out[g, 1 - i, 46 + k] = v


@njit(cache=True)
def featurize_kernel(out, pos, ori, held, held_soup, obj, soup, counter_key, static_key, counters,
                     pot_order, pose_static, cell_x, cell_y, cook_time, rules, obj_cat, held_cat_of,
                     held_slot):
    """Fill out[g, i] (96 float32) for every game g and chef i; every slot is written."""
    n = pos.shape[0]
    nk = counters.shape[0]
    cat = np.empty(max(nk, 1), np.int64)
    best = np.empty(6, np.int64)
    no_key = np.iinfo(np.int64).max
    for g in range(n):
        for k in range(nk):
            cat[k] = obj_cat[obj[g, counters[k]]]
        for i in range(2):
            c0 = pos[g, i]
            pose = c0 * 4 + ori[g, i]
            px = cell_x[c0]
            py = cell_y[c0]
            h = held[g, i]
            for k in range(4):
                _put(out, g, i, k, pose_static[pose, k])
                _put(out, g, i, 42 + k, pose_static[pose, 4 + k])
                _put(out, g, i, 4 + k, 0.0)
            if h > 0:
                _put(out, g, i, 4 + held_slot[h], 1.0)
            for k in range(6):
                best[k] = static_key[pose, k]
            for k in range(nk):
                key = counter_key[pose, k]
                ck = cat[k]
                if key < best[ck]:
                    best[ck] = key
            hc = held_cat_of[h]
            # onion, tomato, dish, soup (+ its 2 counts), serving, empty counter: slots 8..21
            slot = 8
            for ct in range(6):
                bk = best[ct]
                if ct != hc and bk != no_key:
                    bc = bk & 0xFFFF
                    _put(out, g, i, slot, cell_x[bc] - px)
                    _put(out, g, i, slot + 1, cell_y[bc] - py)
                else:
                    _put(out, g, i, slot, 0.0)
                    _put(out, g, i, slot + 1, 0.0)
                slot += 2
                if ct == 3:
                    if h == 4:
                        _put(out, g, i, slot, held_soup[g, i, 0])
                        _put(out, g, i, slot + 1, held_soup[g, i, 1])
                    elif bk != no_key:
                        bc = bk & 0xFFFF
                        _put(out, g, i, slot, soup[g, bc, 0])
                        _put(out, g, i, slot + 1, soup[g, bc, 1])
                    else:
                        _put(out, g, i, slot, 0.0)
                        _put(out, g, i, slot + 1, 0.0)
                    slot += 2
            # the two closest pots: slots 22..41
            for k in range(2):
                base = 22 + 10 * k
                pc = pot_order[pose, k]
                for m in range(10):
                    _put(out, g, i, base + m, 0.0)
                if pc < 0:
                    continue
                _put(out, g, i, base, 1.0)
                if obj[g, pc] != 4:
                    _put(out, g, i, base + 1, 1.0)
                else:
                    n_on = soup[g, pc, 0]
                    n_tom = soup[g, pc, 1]
                    tick = soup[g, pc, 2]
                    ctime = cook_time[n_on, n_tom]
                    if n_on + n_tom == 3:
                        _put(out, g, i, base + 2, 1.0)
                    ready = tick >= ctime and tick >= 0 and (rules == 1 or n_on + n_tom == 3)
                    if tick >= 0 and not ready:
                        _put(out, g, i, base + 3, 1.0)
                        _put(out, g, i, base + 7, ctime - tick)
                    if ready:
                        _put(out, g, i, base + 4, 1.0)
                    _put(out, g, i, base + 5, n_on)
                    _put(out, g, i, base + 6, n_tom)
                _put(out, g, i, base + 8, cell_x[pc] - px)
                _put(out, g, i, base + 9, cell_y[pc] - py)
        for i in range(2):
            ci = pos[g, i]
            cj = pos[g, 1 - i]
            out[g, i, 92] = cell_x[cj] - cell_x[ci]
            out[g, i, 93] = cell_y[cj] - cell_y[ci]
            out[g, i, 94] = cell_x[ci]
            out[g, i, 95] = cell_y[ci]


def _rules_code(rules: str) -> int:
    if rules not in ("2019", "new"):
        raise ValueError(f"unknown rules {rules!r}; choose '2019' or 'new'")
    return 0 if rules == "2019" else 1


FEATURE_SPECS = ("default", "overcooked_ai")


def featurize(layout: Layout, state: GameState, out: np.ndarray | None = None, rules: str = "2019",
              spec: str = "default") -> np.ndarray:
    """The 96-feature observation of both players of every game: float32 array (N, 2, 96).

    ``spec="default"`` is this project's encoding (docs/observations.md); ``spec="overcooked_ai"``
    is overcooked-ai's ``featurize_state`` as human_aware_rl calls it, value for value (same 96
    slots and names; see :mod:`mesh.env.features_overcooked_ai`; ``rules`` does not enter it).
    """
    code = _rules_code(rules)
    if out is None:
        out = np.empty((state.n, 2, N_FEATURES), np.float32)
    if spec == "overcooked_ai":
        return featurize_overcooked_ai(layout, state, out, _per_layout(OvercookedAITables, layout))
    if spec != "default":
        raise ValueError(f"unknown feature spec {spec!r}; choose one of {', '.join(map(repr, FEATURE_SPECS))}.")
    tab = tables_for(layout)
    featurize_kernel(out, state.pos, state.ori, state.held, state.held_soup, state.obj, state.soup,
                     tab.counter_key, tab.static_key, tab.counters, tab.pot_order, tab.pose_static, tab.cell_x,
                     tab.cell_y, layout.cook_time, code, _OBJ_CAT, _HELD_CAT, _HELD_SLOT)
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


_TERRAIN_CHANNEL = {POT: 10, COUNTER: 11, ONION_DISP: 12, TOMATO_DISP: 13, DISH_DISP: 14, SERVE: 15}


class LosslessTables:
    """Static per-layout tables for :func:`lossless`: the terrain channels as a ready grid."""

    def __init__(self, layout: Layout):
        self.layout = layout
        grid = np.zeros((layout.n_cells, N_LOSSLESS_CHANNELS), np.float32)
        for c, code in enumerate(layout.terrain):
            ch = _TERRAIN_CHANNEL.get(int(code))
            if ch is not None:
                grid[c, ch] = 1.0
        self.template = grid.ravel()  # flat (y, x, channel) order, as the output


def lossless_tables_for(layout: Layout) -> LosslessTables:
    return _per_layout(LosslessTables, layout)


@njit(cache=True, inline="always")
def _lossless_players(grid, g, i, pos, ori, held, held_soup):
    """Chef i's view of both chefs on its flat grid: location, facing, then what each one holds."""
    for k in range(2):
        p = i if k == 0 else 1 - i
        b = pos[g, p] * 26
        grid[b + k] = 1
        grid[b + 2 + 4 * k + ori[g, p]] = 1
        h = held[g, p]
        if h == 4:
            grid[b + 18] = held_soup[g, p, 0]
            grid[b + 19] = held_soup[g, p, 1]
            grid[b + 21] = 1
        elif h == 3:
            grid[b + 22] = 1
        elif h == 1:
            grid[b + 23] = 1
        elif h == 2:
            grid[b + 24] = 1


@njit(cache=True)
def lossless_kernel(out, pos, ori, held, held_soup, obj, soup, t, terrain, template, cook_time, horizon, rules):
    """Fill out[g, i] (flat H*W*26: cell-major, then channel) for every game and chef; all of it.

    Chef 0's grid starts from the terrain template; chef 1's is a copy of it with the own/partner
    channels (0..9) exchanged on the two chefs' cells, which is exact whenever the chefs stand on
    different cells (else it is built from the shared part like chef 0's).
    """
    n = pos.shape[0]
    n_cells = terrain.shape[0]
    size = template.shape[0]
    for g in range(n):
        grid = out[g, 0]
        for k in range(size):
            grid[k] = template[k]
        for c in range(n_cells):
            o = obj[g, c]
            if o == 0:
                continue
            b = c * 26
            if o == 4:
                n_on = soup[g, c, 0]
                n_tom = soup[g, c, 1]
                tick = soup[g, c, 2]
                ct = cook_time[n_on, n_tom]
                if terrain[c] == 5 and tick < 0:
                    grid[b + 16] = n_on
                    grid[b + 17] = n_tom
                else:
                    grid[b + 18] = n_on
                    grid[b + 19] = n_tom
                    ready = tick >= ct and (rules == 1 or n_on + n_tom == 3)
                    if ready:
                        grid[b + 21] = 1
                    elif tick >= 0:
                        grid[b + 20] = ct - tick
            elif o == 3:
                grid[b + 22] = 1
            elif o == 1:
                grid[b + 23] = 1
            elif o == 2:
                grid[b + 24] = 1
        if horizon > 0 and horizon - t[g] < 40:
            for c in range(n_cells):
                grid[c * 26 + 25] = 1
        other = out[g, 1]
        c0 = pos[g, 0]
        c1 = pos[g, 1]
        if c0 == c1:
            for k in range(size):
                other[k] = grid[k]
            _lossless_players(grid, g, 0, pos, ori, held, held_soup)
            _lossless_players(other, g, 1, pos, ori, held, held_soup)
            continue
        _lossless_players(grid, g, 0, pos, ori, held, held_soup)
        for k in range(size):
            other[k] = grid[k]
        for c in (c0, c1):
            b = c * 26
            other[b] = grid[b + 1]
            other[b + 1] = grid[b]
            for d in range(4):
                other[b + 2 + d] = grid[b + 6 + d]
                other[b + 6 + d] = grid[b + 2 + d]


def lossless(layout: Layout, state: GameState, horizon: int = 400, out: np.ndarray | None = None,
             rules: str = "2019") -> np.ndarray:
    """The lossless grid encoding of both players: float32 array (N, 2, H, W, 26).

    ``urgency`` is 1 everywhere in the last 40 steps before ``horizon`` (0 disables it).
    """
    tab = lossless_tables_for(layout)
    shape = (state.n, 2, layout.height, layout.width, N_LOSSLESS_CHANNELS)
    if out is None:
        out = np.empty(shape, np.float32)
    contiguous = out.flags.c_contiguous
    flat = out.reshape(state.n, 2, -1) if contiguous else np.empty((state.n, 2, tab.template.shape[0]), out.dtype)
    lossless_kernel(flat, state.pos, state.ori, state.held, state.held_soup, state.obj, state.soup, state.t,
                    layout.terrain, tab.template, layout.cook_time, horizon, _rules_code(rules))
    if not contiguous:
        out[...] = flat.reshape(shape)
    return out


__all__ = ["featurize", "lossless", "FEATURE_SPECS", "feature_names", "player_feature_names", "N_FEATURES",
           "N_LOSSLESS_CHANNELS", "LOSSLESS_CHANNELS", "DIRECTIONS", "FLOOR", "COUNTER", "POT"]
