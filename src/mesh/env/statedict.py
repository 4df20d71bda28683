"""Game states to and from overcooked-ai state dicts: the legacy 2019 schema and the current one.

Legacy (the 2019 trials)::

    {'players': [{'position': [x, y], 'orientation': [dx, dy],
                  'held_object': {'name': 'soup', 'position': [x, y], 'state': ['onion', 3, 20]}}],
     'objects': {'x,y': {'name': 'onion', 'position': [x, y]}},
     'order_list': ['onion'], 'pot_explosion': False}

A legacy soup state is ``[ingredient, n_items, cook_time]`` with 0 meaning "not cooking yet".

Current overcooked-ai (``OvercookedState.to_dict``): players with ``held_object`` (None or an
object dict), ``objects`` as a list, soups with ``_ingredients`` and ``cooking_tick`` (-1 idle),
``bonus_orders``, ``all_orders`` and ``timestep``. Bonus orders are part of the layout here
(``Layout.bonus_orders``, fixed for the game as in overcooked-ai), and so are the orders: a
state dict whose ``bonus_orders`` or (non-empty) ``all_orders`` differ from its layout's is
refused with a :class:`StateError`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mesh.env.layout import DIRECTIONS, Layout
from mesh.env.state import DISH, NOTHING, OBJECT_CODES, OBJECT_NAMES, ONION, SOUP, TOMATO, GameState
from mesh.errors import StateError

_DIR_INDEX = {d: i for i, d in enumerate(DIRECTIONS)}


def _xy(value: Any, what: str) -> tuple[int, int]:
    try:
        x, y = value
        return int(x), int(y)
    except (TypeError, ValueError):
        raise StateError(f"{what} must be a pair of integers, got {value!r}.") from None


def _cell(layout: Layout, value: Any, what: str) -> int:
    x, y = _xy(value, what)
    if not (0 <= x < layout.width and 0 <= y < layout.height):
        raise StateError(f"{what} {[x, y]} lies outside the {layout.width}x{layout.height} layout '{layout.name}'.")
    return layout.cell(x, y)


def _soup_numbers(obj: dict, what: str) -> tuple[int, int, int]:
    """(onions, tomatoes, tick) of a soup dict in either schema."""
    if "state" in obj:
        try:
            ingredient, n_items, time = obj["state"]
            n_items, time = int(n_items), int(time)
        except (TypeError, ValueError):
            raise StateError(f"{what} has a malformed legacy soup state {obj.get('state')!r}.") from None
        if ingredient not in ("onion", "tomato") or not 0 <= n_items <= 3:
            raise StateError(f"{what} has a malformed legacy soup state {obj['state']!r}.")
        tick = -1 if time == 0 else time
        return (n_items, 0, tick) if ingredient == "onion" else (0, n_items, tick)
    ingredients = obj.get("_ingredients", obj.get("ingredients", []))
    names = [i["name"] if isinstance(i, dict) else i for i in ingredients]
    if any(n not in ("onion", "tomato") for n in names) or len(names) > 3:
        raise StateError(f"{what} has malformed soup ingredients {names!r}.")
    tick = obj.get("cooking_tick", obj.get("_cooking_tick", -1))
    return names.count("onion"), names.count("tomato"), int(tick)


def state_from_dict(d: dict, layout: Layout) -> GameState:
    """One game (a batch of one) from an overcooked-ai state dict of either schema."""
    if not isinstance(d, dict) or "players" not in d:
        raise StateError("a state dict needs a 'players' list.")
    players = d["players"]
    if len(players) != 2:
        raise StateError(f"a state must have exactly 2 players, got {len(players)}.")
    s = GameState.empty(1, layout.n_cells)
    for p, pl in enumerate(players):
        what = f"player {p}"
        s.pos[0, p] = _cell(layout, pl.get("position"), f"{what}'s position")
        ori = _xy(pl.get("orientation"), f"{what}'s orientation")
        if ori not in _DIR_INDEX:
            raise StateError(f"{what}'s orientation {list(ori)} is not one of {[list(x) for x in DIRECTIONS]}.")
        s.ori[0, p] = _DIR_INDEX[ori]
        held = pl.get("held_object")
        if held:
            name = held.get("name")
            if name not in OBJECT_CODES or name == "nothing":
                raise StateError(f"{what} holds an unknown object {name!r}.")
            s.held[0, p] = OBJECT_CODES[name]
            if name == "soup":
                s.held_soup[0, p] = _soup_numbers(held, f"{what}'s soup")
    objects = d.get("objects", {})
    items = objects.values() if isinstance(objects, dict) else objects
    for obj in items:
        name = obj.get("name")
        if name not in OBJECT_CODES or name == "nothing":
            raise StateError(f"object {obj!r} has an unknown name.")
        c = _cell(layout, obj.get("position"), f"the {name} object's position")
        s.obj[0, c] = OBJECT_CODES[name]
        if name == "soup":
            s.soup[0, c] = _soup_numbers(obj, f"the soup at {obj.get('position')}")
    _check_bonus_orders(d, layout)
    s.t[0] = int(d.get("timestep", 0))
    if s.pos[0, 0] == s.pos[0, 1]:
        raise StateError("both players stand on the same cell.")
    return s


def _orders_dict(orders) -> list[dict]:
    return [{"ingredients": ["onion"] * a + ["tomato"] * b} for a, b in orders]


def _order_counts(orders: Any, what: str) -> set[tuple[int, int]]:
    try:
        names = [list(o["ingredients"]) if isinstance(o, dict) else list(o) for o in orders]
    except (TypeError, KeyError):
        raise StateError(f"the state's {what} must be a list of {{'ingredients': [...]}} dicts.") from None
    return {(n.count("onion"), n.count("tomato")) for n in names}


def _check_bonus_orders(d: dict, layout: Layout) -> None:
    """A state's orders and bonus orders must be its layout's: here they are fixed per layout (and game)."""
    orders = d.get("all_orders") or []
    if orders and _order_counts(orders, "all_orders") != set(layout.orders):
        theirs = sorted(_order_counts(orders, "all_orders"))
        raise StateError(f"the state's orders (onions, tomatoes) {theirs} differ from those of layout "
                         f"'{layout.name}' {sorted(layout.orders)}; orders are fixed per layout here "
                         "(set them with the layout's start_all_orders).")
    bonus = d.get("bonus_orders") or []
    if _order_counts(bonus, "bonus_orders") != set(layout.bonus_orders):
        theirs = sorted(_order_counts(bonus, "bonus_orders"))
        raise StateError(f"the state's bonus orders (onions, tomatoes) {theirs} differ from those of layout "
                         f"'{layout.name}' {sorted(layout.bonus_orders)}; bonus orders are fixed per layout "
                         "here (set them with the layout's start_bonus_orders).")


def _legacy_soup(nums: np.ndarray, xy: list[int]) -> dict:
    n_on, n_tom, tick = (int(v) for v in nums)
    if n_on and n_tom:
        raise StateError("a soup mixing onions and tomatoes has no legacy (2019) representation.")
    ingredient = "tomato" if n_tom else "onion"
    return {"name": "soup", "position": xy, "state": [ingredient, n_on + n_tom, 0 if tick < 0 else tick]}


def state_to_legacy_dict(s: GameState, layout: Layout, game: int = 0, order_list=("onion",)) -> dict:
    """The legacy 2019 dict of one game of a batch (``order_list`` is not part of the game state)."""
    players = []
    for p in range(2):
        x, y = layout.xy(int(s.pos[game, p]))
        pl: dict[str, Any] = {"position": [x, y], "orientation": list(DIRECTIONS[int(s.ori[game, p])])}
        h = int(s.held[game, p])
        if h == SOUP:
            pl["held_object"] = _legacy_soup(s.held_soup[game, p], [x, y])
        elif h != NOTHING:
            pl["held_object"] = {"name": OBJECT_NAMES[h], "position": [x, y]}
        players.append(pl)
    objects = {}
    for c in np.flatnonzero(s.obj[game]):
        x, y = layout.xy(int(c))
        o = int(s.obj[game, c])
        objects[f"{x},{y}"] = (_legacy_soup(s.soup[game, c], [x, y]) if o == SOUP
                               else {"name": OBJECT_NAMES[o], "position": [x, y]})
    return {"players": players, "objects": objects, "order_list": list(order_list), "pot_explosion": False}


def _new_soup(nums: np.ndarray, xy: list[int], layout: Layout) -> dict:
    n_on, n_tom, tick = (int(v) for v in nums)
    ingredients = [{"name": "onion", "position": xy}] * n_on + [{"name": "tomato", "position": xy}] * n_tom
    cook = int(layout.cook_time[n_on, n_tom])
    idle = tick < 0
    ready = not idle and tick >= cook
    return {"name": "soup", "position": xy, "_ingredients": [dict(i) for i in ingredients],
            "cooking_tick": tick, "is_cooking": not idle and not ready, "is_ready": ready, "is_idle": idle,
            "cook_time": -1 if idle else cook, "_cooking_tick": tick}


def state_to_dict(s: GameState, layout: Layout, game: int = 0) -> dict:
    """The current overcooked-ai dict (``OvercookedState.to_dict`` schema) of one game of a batch."""
    players = []
    for p in range(2):
        x, y = layout.xy(int(s.pos[game, p]))
        h = int(s.held[game, p])
        held = None
        if h == SOUP:
            held = _new_soup(s.held_soup[game, p], [x, y], layout)
        elif h in (ONION, TOMATO, DISH):
            held = {"name": OBJECT_NAMES[h], "position": [x, y]}
        players.append({"position": [x, y], "orientation": list(DIRECTIONS[int(s.ori[game, p])]),
                        "held_object": held})
    objects = []
    for c in np.flatnonzero(s.obj[game]):
        x, y = layout.xy(int(c))
        o = int(s.obj[game, c])
        objects.append(_new_soup(s.soup[game, c], [x, y], layout) if o == SOUP
                       else {"name": OBJECT_NAMES[o], "position": [x, y]})
    return {"players": players, "objects": objects, "bonus_orders": _orders_dict(layout.bonus_orders),
            "all_orders": _orders_dict(layout.orders), "timestep": int(s.t[game])}
