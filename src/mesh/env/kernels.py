"""Numba kernels of the game dynamics: one call steps N games over fixed-shape arrays.

Written by hand because no library implements Overcooked's rules; numba compiles the per-game
loop to machine code (cached on disk), which is what makes stepping millions of games per second
possible on a CPU. Rules (``rules`` argument): 0 = the 2019 rules the human trials were recorded
under (cooking starts by itself when the third item goes in), 1 = the newer overcooked-ai rules
(any mix of up to three ingredients; an empty-handed interact on the pot starts cooking).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mesh.env.events import (
    EV_COOK_START,
    EV_NOOP,
    EV_PICKUP_DISH_COUNTER,
    EV_PICKUP_DISH_DISPENSER,
    EV_PICKUP_ONION_COUNTER,
    EV_PICKUP_ONION_DISPENSER,
    EV_PICKUP_SOUP_COUNTER,
    EV_PICKUP_SOUP_POT,
    EV_PICKUP_TOMATO_COUNTER,
    EV_PICKUP_TOMATO_DISPENSER,
    EV_PLACE_DISH_COUNTER,
    EV_PLACE_ONION_COUNTER,
    EV_PLACE_SOUP_COUNTER,
    EV_PLACE_TOMATO_COUNTER,
    EV_POT_ONION,
    EV_POT_TOMATO,
    EV_SERVE_SOUP,
    F_ALL_POTS_FULL,
    F_COOK_STARTED,
    F_POT_FILLED,
    F_POT_WAS_EMPTY,
    F_SERVE_REWARDED,
    F_USEFUL_DISH,
)
from mesh.env.layout import COUNTER, DISH_DISP, ONION_DISP, POT, SERVE, TOMATO_DISP

NOTHING, ONION, TOMATO, DISH, SOUP = 0, 1, 2, 3, 4
INTERACT, STAY = 5, 4
RULES_2019, RULES_NEW = 0, 1
TICK_MAX = 30000

_PICKUP_COUNTER = np.array([0, EV_PICKUP_ONION_COUNTER, EV_PICKUP_TOMATO_COUNTER, EV_PICKUP_DISH_COUNTER,
                            EV_PICKUP_SOUP_COUNTER], dtype=np.int8)
_PLACE_COUNTER = np.array([0, EV_PLACE_ONION_COUNTER, EV_PLACE_TOMATO_COUNTER, EV_PLACE_DISH_COUNTER,
                           EV_PLACE_SOUP_COUNTER], dtype=np.int8)


@njit(cache=True, inline="always")
def _soup_ready(soup, g, c, cook_time, rules):
    n_on = soup[g, c, 0]
    n_tom = soup[g, c, 1]
    tick = soup[g, c, 2]
    if tick < 0:
        return False
    if rules == RULES_2019 and n_on + n_tom != 3:
        return False
    return tick >= cook_time[n_on, n_tom]


@njit(cache=True)
def _dishes_in_play(held, obj, g, counters):
    n = 0
    for p in range(2):
        if held[g, p] == DISH:
            n += 1
    for k in range(counters.shape[0]):
        if obj[g, counters[k]] == DISH:
            n += 1
    return n


@njit(cache=True)
def _cooking_or_ready_pots(obj, soup, g, pots):
    n = 0
    for k in range(pots.shape[0]):
        c = pots[k]
        if obj[g, c] == SOUP and soup[g, c, 2] >= 0:
            n += 1
    return n


@njit(cache=True)
def _all_pots_full(obj, soup, g, pots):
    for k in range(pots.shape[0]):
        c = pots[k]
        if obj[g, c] != SOUP or soup[g, c, 0] + soup[g, c, 1] < 3:
            return False
    return pots.shape[0] > 0


@njit(cache=True)
def step_kernel(pos, ori, held, held_soup, obj, soup, t, actions,
                terrain, facing, move_to, pots, counters, soup_value, cook_time, rules,
                reward, ev_code, ev_cell, ev_flags):
    """Step every game once, in place. Interacts first (player 0 then 1), then movement, then cooking.

    Under the 2019 rules a full pot's tick keeps counting after the soup is ready (as recorded in
    the human trials); under the newer rules it stops at the recipe's cook time.
    """
    n_games = pos.shape[0]
    for g in range(n_games):
        reward[g] = 0.0
        # ---- interactions, in player order, on the tile each player faces
        for p in range(2):
            ev_code[g, p] = 0
            ev_cell[g, p] = -1
            ev_flags[g, p] = 0
            if actions[g, p] != INTERACT:
                continue
            target = facing[pos[g, p] * 4 + ori[g, p]]
            ev_code[g, p] = EV_NOOP
            if target < 0:
                continue
            ev_cell[g, p] = target
            kind = terrain[target]
            h = held[g, p]
            if kind == COUNTER:
                if h != NOTHING and obj[g, target] == NOTHING:
                    obj[g, target] = h
                    if h == SOUP:
                        for k in range(3):
                            soup[g, target, k] = held_soup[g, p, k]
                            held_soup[g, p, k] = 0
                    held[g, p] = NOTHING
                    ev_code[g, p] = _PLACE_COUNTER[h]
                elif h == NOTHING and obj[g, target] != NOTHING:
                    o = obj[g, target]
                    held[g, p] = o
                    if o == SOUP:
                        for k in range(3):
                            held_soup[g, p, k] = soup[g, target, k]
                            soup[g, target, k] = 0
                    obj[g, target] = NOTHING
                    ev_code[g, p] = _PICKUP_COUNTER[o]
            elif kind == ONION_DISP:
                if h == NOTHING:
                    held[g, p] = ONION
                    ev_code[g, p] = EV_PICKUP_ONION_DISPENSER
            elif kind == TOMATO_DISP:
                if h == NOTHING:
                    held[g, p] = TOMATO
                    ev_code[g, p] = EV_PICKUP_TOMATO_DISPENSER
            elif kind == DISH_DISP:
                if h == NOTHING:
                    if _dishes_in_play(held, obj, g, counters) < _cooking_or_ready_pots(obj, soup, g, pots):
                        ev_flags[g, p] |= F_USEFUL_DISH
                    held[g, p] = DISH
                    ev_code[g, p] = EV_PICKUP_DISH_DISPENSER
            elif kind == POT:
                has_soup = obj[g, target] == SOUP
                if h == DISH:
                    if has_soup and _soup_ready(soup, g, target, cook_time, rules):
                        held[g, p] = SOUP
                        for k in range(3):
                            held_soup[g, p, k] = soup[g, target, k]
                            soup[g, target, k] = 0
                        obj[g, target] = NOTHING
                        ev_code[g, p] = EV_PICKUP_SOUP_POT
                elif h == ONION or h == TOMATO:
                    n_items = 0
                    idle = True
                    same_type = True
                    if has_soup:
                        n_items = soup[g, target, 0] + soup[g, target, 1]
                        idle = soup[g, target, 2] < 0
                        if h == ONION:
                            same_type = soup[g, target, 1] == 0
                        else:
                            same_type = soup[g, target, 0] == 0
                    if rules == RULES_2019:
                        ok = (not has_soup) or (n_items < 3 and same_type)
                    else:
                        ok = (not has_soup) or (n_items < 3 and idle)
                    if ok:
                        if not has_soup:
                            obj[g, target] = SOUP
                            soup[g, target, 0] = 0
                            soup[g, target, 1] = 0
                            soup[g, target, 2] = -1
                            ev_flags[g, p] |= F_POT_WAS_EMPTY
                        if h == ONION:
                            soup[g, target, 0] += 1
                            ev_code[g, p] = EV_POT_ONION
                        else:
                            soup[g, target, 1] += 1
                            ev_code[g, p] = EV_POT_TOMATO
                        held[g, p] = NOTHING
                        if n_items + 1 == 3:
                            ev_flags[g, p] |= F_POT_FILLED
                            if rules == RULES_2019:
                                # Cooking starts by itself: tick 0 now, 1 after this step's cooking.
                                soup[g, target, 2] = 0
                                ev_flags[g, p] |= F_COOK_STARTED
                            if _all_pots_full(obj, soup, g, pots):
                                ev_flags[g, p] |= F_ALL_POTS_FULL
                elif h == NOTHING and rules == RULES_NEW:
                    if has_soup and soup[g, target, 2] < 0 and soup[g, target, 0] + soup[g, target, 1] > 0:
                        soup[g, target, 2] = 0
                        ev_code[g, p] = EV_COOK_START
                        ev_flags[g, p] |= F_COOK_STARTED
            elif kind == SERVE:
                if h == SOUP:
                    value = soup_value[held_soup[g, p, 0], held_soup[g, p, 1]]
                    if value > 0:
                        ev_flags[g, p] |= F_SERVE_REWARDED
                    reward[g] += value
                    held[g, p] = NOTHING
                    for k in range(3):
                        held_soup[g, p, k] = 0
                    ev_code[g, p] = EV_SERVE_SOUP
        # ---- movement; a joint move that ends on one cell or swaps cells leaves both in place
        old0 = pos[g, 0]
        old1 = pos[g, 1]
        new0 = old0
        new1 = old1
        a0 = actions[g, 0]
        a1 = actions[g, 1]
        if a0 < STAY:
            new0 = move_to[old0 * 4 + a0]
            ori[g, 0] = a0
        if a1 < STAY:
            new1 = move_to[old1 * 4 + a1]
            ori[g, 1] = a1
        if new0 == new1 or (new0 == old1 and new1 == old0):
            new0 = old0
            new1 = old1
        pos[g, 0] = new0
        pos[g, 1] = new1
        # ---- cooking: one tick per step for every cooking soup in a pot, capped at its cook time
        for k in range(pots.shape[0]):
            c = pots[k]
            if obj[g, c] != SOUP:
                continue
            n_on = soup[g, c, 0]
            n_tom = soup[g, c, 1]
            tick = soup[g, c, 2]
            if rules == RULES_2019:
                # The 2019 game kept counting past the cook time (the trials show ticks > 20);
                # saturate well below the int16 limit.
                if n_on + n_tom == 3 and tick < TICK_MAX:
                    soup[g, c, 2] = 1 if tick < 0 else tick + 1
            elif tick >= 0 and tick < cook_time[n_on, n_tom]:
                soup[g, c, 2] = tick + 1
        t[g] += 1


@njit(cache=True)
def check_actions(actions):
    """Index of the first action outside 0..5, or -1."""
    flat = actions.ravel()
    for i in range(flat.shape[0]):
        if flat[i] < 0 or flat[i] > 5:
            return i
    return -1
