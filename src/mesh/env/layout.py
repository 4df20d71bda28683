"""Kitchen layouts: parsing overcooked-ai ``.layout`` files and the static tables the engine uses.

A layout file is a Python literal dict with a ``"grid"`` string (rows of terrain characters) and
optional recipe settings. Terrain characters: ``X`` counter, ``O`` onion dispenser, ``T`` tomato
dispenser, ``D`` dish dispenser, ``P`` pot, ``S`` serving window, space floor, ``1``/``2`` the
players' start cells (floor).

Cells are numbered row-major: ``cell = y * width + x``. Directions follow overcooked-ai's order:
0 north (0, -1), 1 south (0, 1), 2 east (1, 0), 3 west (-1, 0).
"""

from __future__ import annotations

import ast
from collections import deque
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

from mesh.errors import LayoutError
from mesh.layout_names import LAYOUT_ALIASES as LAYOUT_ALIASES
from mesh.layout_names import STUDY_LAYOUTS as STUDY_LAYOUTS
from mesh.layout_names import imported_layout_names as imported_layout_names
from mesh.layout_names import imported_layout_path as _imported_layout_path
from mesh.layout_names import imported_note, layout_names

# Terrain codes.
FLOOR, COUNTER, ONION_DISP, TOMATO_DISP, DISH_DISP, POT, SERVE = range(7)
TERRAIN_CHARS = {" ": FLOOR, "X": COUNTER, "O": ONION_DISP, "T": TOMATO_DISP, "D": DISH_DISP,
                 "P": POT, "S": SERVE, "1": FLOOR, "2": FLOOR}
TERRAIN_TO_CHAR = {FLOOR: " ", COUNTER: "X", ONION_DISP: "O", TOMATO_DISP: "T", DISH_DISP: "D",
                   POT: "P", SERVE: "S"}

DIRECTIONS = ((0, -1), (0, 1), (1, 0), (-1, 0))  # north, south, east, west


MAX_INGREDIENTS = 3
DEFAULT_COOK_TIME = 20
DEFAULT_SOUP_VALUE = 20.0
UNREACHABLE = 1000  # added to the Manhattan distance of targets no path reaches


@dataclass(frozen=True, eq=False)
class Layout:
    """A parsed kitchen: terrain, start cells, recipe tables and precomputed path tables."""

    name: str
    grid: tuple[str, ...]
    start_cells: tuple[int, int]
    # value[n_onions, n_tomatoes] of a delivered soup and its cook time, for 0..3 of each.
    soup_value: np.ndarray = field(repr=False)
    cook_time: np.ndarray = field(repr=False)
    orders: tuple[tuple[int, int], ...] = ((3, 0),)
    # Orders worth ``order_bonus`` times their value (overcooked-ai's ``start_bonus_orders``); fixed
    # for the whole game, as in overcooked-ai, and already applied in ``soup_value``.
    bonus_orders: tuple[tuple[int, int], ...] = ()
    order_bonus: float = 2.0
    # Hidden orders (``"hidden_orders": {"seer": 1, "kinds": ["onion", "tomato"]}``): each game's current
    # order is drawn per soup and shown to chef ``order_seer`` only; games on such a layout are played
    # through :class:`mesh.env.orders.OrderedEngine` (reward by order). -1: the layout's fixed orders.
    order_seer: int = -1
    order_kinds: tuple[str, ...] = ()

    @property
    def height(self) -> int:
        return len(self.grid)

    @property
    def width(self) -> int:
        return len(self.grid[0])

    @property
    def n_cells(self) -> int:
        return self.height * self.width

    @cached_property
    def terrain(self) -> np.ndarray:
        """Terrain code per cell, shape (n_cells,), int8."""
        return np.array([TERRAIN_CHARS[ch] for row in self.grid for ch in row], dtype=np.int8)

    @cached_property
    def walkable(self) -> np.ndarray:
        return self.terrain == FLOOR

    def cell(self, x: int, y: int) -> int:
        return y * self.width + x

    def xy(self, cell: int) -> tuple[int, int]:
        return int(cell % self.width), int(cell // self.width)

    def cells_of(self, code: int) -> np.ndarray:
        return np.flatnonzero(self.terrain == code).astype(np.int32)

    @cached_property
    def pot_cells(self) -> np.ndarray:
        return self.cells_of(POT)

    @cached_property
    def counter_cells(self) -> np.ndarray:
        return self.cells_of(COUNTER)

    @cached_property
    def facing(self) -> np.ndarray:
        """Cell faced from (cell, direction), index ``cell * 4 + d``; -1 off the grid."""
        out = np.full(self.n_cells * 4, -1, dtype=np.int32)
        for c in range(self.n_cells):
            x, y = self.xy(c)
            for d, (dx, dy) in enumerate(DIRECTIONS):
                nx, ny = x + dx, y + dy
                if 0 <= nx < self.width and 0 <= ny < self.height:
                    out[c * 4 + d] = self.cell(nx, ny)
        return out

    @cached_property
    def move_to(self) -> np.ndarray:
        """Cell reached by moving in direction d from cell c (c itself when blocked)."""
        out = np.arange(self.n_cells * 4, dtype=np.int32) // 4
        walk = self.walkable
        for i, target in enumerate(self.facing):
            if target >= 0 and walk[target]:
                out[i] = target
        return out

    @cached_property
    def interact_cost(self) -> np.ndarray:
        """Actions needed from pose (cell, direction) to interact with each cell, shape (n_cells*4, n_cells).

        The cost is the shortest number of moves to a pose facing the target plus one interact,
        ignoring the other chef (as overcooked-ai's motion planner does). Targets no path reaches
        cost ``UNREACHABLE`` plus their Manhattan distance, so that "closest" still orders them.
        Written by hand: a BFS over (cell, direction) poses on tiny grids, done once per layout.
        """
        n = self.n_cells
        poses = n * 4
        move_to = self.move_to
        walk = self.walkable
        # Reverse BFS from every goal would be tidier; forward BFS from each walkable pose is
        # at most ~60 cells x 4 poses on the study layouts and takes milliseconds.
        cost = np.full((poses, n), -1, dtype=np.int32)
        for start in range(poses):
            if not walk[start // 4]:
                continue
            dist = np.full(poses, -1, dtype=np.int32)
            dist[start] = 0
            queue = deque([start])
            while queue:
                p = queue.popleft()
                c = p // 4
                for d in range(4):
                    q = move_to[c * 4 + d] * 4 + d
                    if dist[q] < 0:
                        dist[q] = dist[p] + 1
                        queue.append(q)
            for p in np.flatnonzero(dist >= 0):
                target = self.facing[p]
                if target >= 0:
                    val = dist[p] + 1
                    if cost[start, target] < 0 or val < cost[start, target]:
                        cost[start, target] = val
        xs = np.arange(n) % self.width
        ys = np.arange(n) // self.width
        for start in range(poses):
            c = start // 4
            missing = cost[start] < 0
            manhattan = np.abs(xs - xs[c]) + np.abs(ys - ys[c])
            cost[start, missing] = UNREACHABLE + manhattan[missing]
        return cost

    @cached_property
    def pot_order(self) -> np.ndarray:
        """The two pots closest by ``interact_cost`` from each pose, shape (n_cells*4, 2); -1 if absent."""
        out = np.full((self.n_cells * 4, 2), -1, dtype=np.int32)
        pots = self.pot_cells
        if len(pots) == 0:
            return out
        for p in range(self.n_cells * 4):
            order = sorted(pots.tolist(), key=lambda c: (self.interact_cost[p, c], c))[:2]
            out[p, : len(order)] = order
        return out

    def ascii(self) -> str:
        return "\n".join(self.grid)


def _order_list(orders_spec, where: str) -> list[tuple[int, int]]:
    if not isinstance(orders_spec, list | tuple):
        raise LayoutError(f"{where}: orders must be a list of {{'ingredients': [...]}} dicts.")
    orders: list[tuple[int, int]] = []
    for order in orders_spec:
        ingredients = order.get("ingredients", []) if isinstance(order, dict) else []
        if not isinstance(ingredients, list | tuple):
            ingredients = []
        n_on, n_tom = ingredients.count("onion"), ingredients.count("tomato")
        if n_on + n_tom != len(ingredients) or not 1 <= len(ingredients) <= MAX_INGREDIENTS:
            raise LayoutError(f"{where}: an order must list 1 to 3 ingredients, each 'onion' or 'tomato'.")
        orders.append((n_on, n_tom))
    return orders


def _recipe_tables(spec: dict, where: str) -> tuple[np.ndarray, np.ndarray, tuple[tuple[int, int], ...],
                                                     tuple[tuple[int, int], ...], float]:
    """Soup value and cook time per (n_onions, n_tomatoes), the orders, the bonus orders and bonus.

    Follows overcooked-ai's recipe settings; a bonus order (``start_bonus_orders``, which must be
    among the orders) is worth ``order_bonus`` (default 2) times its value.
    """
    orders_spec = spec.get("start_all_orders")
    if orders_spec is None:  # a bare grid or no setting: the 2019 game's single onion soup
        orders_spec = [{"ingredients": ["onion"] * 3}]
    elif orders_spec == []:  # overcooked-ai: an empty list makes every soup of 1 to 3 items an order
        orders_spec = [{"ingredients": ["onion"] * a + ["tomato"] * b}
                       for a in range(MAX_INGREDIENTS + 1) for b in range(MAX_INGREDIENTS + 1 - a) if a + b]
    orders = _order_list(orders_spec, where)
    bonus = _order_list(spec.get("start_bonus_orders") or [], where)
    if len(set(bonus)) != len(bonus) or not set(bonus) <= set(orders):
        raise LayoutError(f"{where}: bonus orders must be distinct and each one of the layout's orders "
                          "(start_all_orders).")
    try:
        order_bonus = float(spec.get("order_bonus", 2))
    except (TypeError, ValueError):
        raise LayoutError(f"{where}: order_bonus must be a number.") from None
    value = np.zeros((4, 4), dtype=np.float32)
    time = np.full((4, 4), int(spec.get("cook_time", DEFAULT_COOK_TIME)), dtype=np.int16)
    if "onion_time" in spec or "tomato_time" in spec:
        ot, tt = int(spec.get("onion_time", 0)), int(spec.get("tomato_time", 0))
        for a in range(4):
            for b in range(4):
                time[a, b] = ot * a + tt * b
    if "recipe_times" in spec:
        for (a, b), t in zip(orders, spec["recipe_times"], strict=False):
            time[a, b] = int(t)
    for a, b in orders:
        if "recipe_values" in spec:
            continue
        if "onion_value" in spec or "tomato_value" in spec:
            value[a, b] = float(spec.get("onion_value", 0)) * a + float(spec.get("tomato_value", 0)) * b
        else:
            value[a, b] = DEFAULT_SOUP_VALUE
    if "recipe_values" in spec:
        for (a, b), v in zip(orders, spec["recipe_values"], strict=False):
            value[a, b] = float(v)
    for a, b in bonus:
        value[a, b] *= order_bonus
    return value, time, tuple(orders), tuple(bonus), order_bonus


def parse_layout(text: str, name: str = "custom", where: str | None = None) -> Layout:
    """Parse the text of an overcooked-ai ``.layout`` file (or a bare grid) into a :class:`Layout`."""
    where = where or f"layout '{name}'"
    stripped = text.strip()
    if stripped.startswith("{"):
        try:
            spec = ast.literal_eval(stripped)
        except (ValueError, SyntaxError) as exc:
            raise LayoutError(f"{where} is not a valid Python literal dict ({exc.__class__.__name__} "
                              f"near line {getattr(exc, 'lineno', '?')}).") from None
        if not isinstance(spec, dict) or not isinstance(spec.get("grid"), str):
            raise LayoutError(f"{where} has no 'grid' string.")
    else:
        spec = {"grid": stripped}
    rows = [row.strip() for row in spec["grid"].strip().split("\n")]
    rows = [r for r in rows if r]
    if not rows:
        raise LayoutError(f"{where} has an empty grid.")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise LayoutError(f"{where}: grid rows have different widths {sorted(widths)}.")
    for y, row in enumerate(rows):
        for x, ch in enumerate(row):
            if ch not in TERRAIN_CHARS:
                raise LayoutError(f"{where}: unknown grid character {ch!r} at x={x}, y={y}.")
    starts: dict[str, int] = {}
    width = len(rows[0])
    for y, row in enumerate(rows):
        for x, ch in enumerate(row):
            if ch in "12":
                if ch in starts:
                    raise LayoutError(f"{where}: player {ch} has more than one start cell.")
                starts[ch] = y * width + x
    if set(starts) != {"1", "2"}:
        raise LayoutError(f"{where}: the grid must mark start cells '1' and '2' for both players.")
    value, time, orders, bonus, order_bonus = _recipe_tables(spec, where)
    if time.min() < 0 or time.max() > 1000:
        raise LayoutError(f"{where}: cook times must lie between 0 and 1000 ticks.")
    seer, kinds = _hidden_orders(spec.get("hidden_orders"), where)
    return Layout(name=name, grid=tuple(rows), start_cells=(starts["1"], starts["2"]),
                  soup_value=value, cook_time=time, orders=orders, bonus_orders=bonus,
                  order_bonus=order_bonus, order_seer=seer, order_kinds=kinds)


def _hidden_orders(spec, where: str) -> tuple[int, tuple[str, ...]]:
    """The seer and the kinds of a layout's ``hidden_orders`` setting ((-1, ()) without one)."""
    if spec is None:
        return -1, ()
    kinds = spec.get("kinds", ["onion", "tomato"]) if isinstance(spec, dict) else None
    seer = spec.get("seer") if isinstance(spec, dict) else None
    known = ("onion", "tomato")
    if (seer not in (0, 1) or not isinstance(kinds, list | tuple) or len(kinds) < 2
            or len(set(kinds)) != len(kinds) or any(k not in known for k in kinds)):
        raise LayoutError(f"{where}: hidden_orders must be {{'seer': 0 or 1, 'kinds': [two or more of "
                          f"'onion', 'tomato']}}.")
    return int(seer), tuple(str(k) for k in kinds)


_CACHE: dict[str, Layout] = {}


def load_layout(name_or_path: str | Path) -> Layout:
    """Load a shipped layout by name (2019 aliases such as ``random0`` accepted) or any ``.layout`` file."""
    key = str(name_or_path)
    if key in _CACHE:
        return _CACHE[key]
    path = Path(key)
    if path.suffix == ".layout" or path.exists():
        if not path.is_file():
            raise LayoutError(f"layout file '{path}' does not exist.")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise LayoutError(f"layout file '{path}' cannot be read ({exc.__class__.__name__}).") from None
        layout = parse_layout(text, name=path.stem, where=f"layout file '{path}'")
    else:
        name = LAYOUT_ALIASES.get(key, key)
        resource = resources.files("mesh.env") / "layouts" / f"{name}.layout"
        imported = None if resource.is_file() else _imported_layout_path(name)
        if imported is not None:
            layout = parse_layout(imported.read_text(encoding="utf-8"), name=name, where=f"layout file '{imported}'")
        elif not resource.is_file():
            raise LayoutError(f"unknown layout '{key}'; known layouts: {', '.join(layout_names())}"
                              f"{imported_note()}.")
        else:
            layout = parse_layout(resource.read_text(encoding="utf-8"), name=name)
    _CACHE[key] = layout
    return layout


def layout_source(name_or_path: str | Path) -> str:
    """The text of a layout as :func:`load_layout` reads it (a shipped layout or a ``.layout`` file)."""
    layout = load_layout(name_or_path)  # raises LayoutError with the reason when it cannot be read
    path = Path(str(name_or_path))
    if path.suffix == ".layout" or path.exists():
        return path.read_text(encoding="utf-8")
    resource = resources.files("mesh.env") / "layouts" / f"{layout.name}.layout"
    if resource.is_file():
        return resource.read_text(encoding="utf-8")
    return _imported_layout_path(layout.name).read_text(encoding="utf-8")


def layout_from_grid(rows: list[str], name: str, **spec) -> Layout:
    """A layout from grid rows (as stored in the 2019 data), with optional recipe settings."""
    spec = dict(spec)
    spec["grid"] = "\n".join(rows)
    return parse_layout(repr(spec), name=name, where=f"layout '{name}'")
