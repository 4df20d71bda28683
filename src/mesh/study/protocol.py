"""The compact per-step state sent to browsers and stored per step, and its inverse.

``{"t": t, "p": [[cell, ori, held, onions, tomatoes, tick], x2], "o": [[cell, obj, onions, tomatoes, tick], ...]}``
``o`` lists every counter or pot cell holding an object; soup numbers are zero for other objects.
"""

from __future__ import annotations

import json

import numpy as np

from mesh.env.layout import Layout
from mesh.env.state import SOUP, GameState


def encode_state(state: GameState, g: int = 0) -> dict:
    """The compact dict of game ``g`` of a batch."""
    players = []
    for i in range(2):
        h = int(state.held[g, i])
        on, tom, tick = (int(v) for v in state.held_soup[g, i]) if h == SOUP else (0, 0, 0)
        players.append([int(state.pos[g, i]), int(state.ori[g, i]), h, on, tom, tick])
    objs = []
    for c in np.flatnonzero(state.obj[g]):
        o = int(state.obj[g, c])
        on, tom, tick = (int(v) for v in state.soup[g, c]) if o == SOUP else (0, 0, 0)
        objs.append([int(c), o, on, tom, tick])
    return {"t": int(state.t[g]), "p": players, "o": objs}


def encode_state_json(state: GameState, g: int = 0) -> str:
    return json.dumps(encode_state(state, g), separators=(",", ":"))


def decode_state(d: dict, layout: Layout) -> GameState:
    """A batch-of-one GameState from :func:`encode_state`'s dict (raises ValueError if malformed)."""
    s = GameState.empty(1, layout.n_cells)
    n = layout.n_cells
    players = d["p"]
    if len(players) != 2:
        raise ValueError("a state needs two players")
    for i, (cell, ori, held, on, tom, tick) in enumerate(players):
        if not (0 <= cell < n and 0 <= ori < 4 and 0 <= held <= 4):
            raise ValueError("player out of range")
        s.pos[0, i], s.ori[0, i], s.held[0, i] = cell, ori, held
        if held == SOUP:
            s.held_soup[0, i] = (on, tom, tick)
    for cell, obj, on, tom, tick in d["o"]:
        if not (0 <= cell < n and 1 <= obj <= 4):
            raise ValueError("object out of range")
        s.obj[0, cell] = obj
        if obj == SOUP:
            s.soup[0, cell] = (on, tom, tick)
    s.t[0] = int(d.get("t", 0))
    return s


def layout_message(layout: Layout) -> dict:
    """What the browser needs once per round to draw the kitchen."""
    return {"name": layout.name, "grid": list(layout.grid), "width": layout.width, "height": layout.height,
            "cook_time": int(layout.cook_time[3, 0])}
