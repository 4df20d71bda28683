"""Overcooked-AI's pixel art: its sprite atlases, and which frame draws each part of a game state.

The four atlases (``chefs``, ``objects``, ``soups``, ``terrain``: 15-pixel frames in a PNG with a
TexturePacker JSON index) are Overcooked-AI's own, shipped unchanged in ``mesh/env/graphics`` with
their MIT notice (``LICENSE-overcooked-ai.txt``). Both the PNG/GIF renderer (:mod:`mesh.env.render`)
and the study's browser kitchen compose a state from these frames by the rules below, so a figure
and the study look alike (and like Overcooked-AI's own visualiser and the 2019 study):

* terrain: one frame per cell (``floor``, ``counter``, ``onions``, ``tomatoes``, ``dishes``,
  ``serve``, ``pot``);
* a soup in a pot: ``soup_idle_tomato_T_onion_O`` until it is ready, then ``soup_cooked_...``
  (the cooking tick is written over the pot, as Overcooked-AI does); a soup elsewhere:
  ``soup_done_...``; other objects by name (``onion``, ``tomato``, ``dish``);
* a chef: the body facing its way (``NORTH``, ``NORTH-onion``, ``NORTH-soup-onion``, ...) and then
  its hat (``NORTH-bluehat``); chef 0 wears blue, chef 1 green (Overcooked-AI's defaults).
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

import numpy as np
from PIL import Image

from mesh.env.layout import (
    COUNTER,
    DISH_DISP,
    FLOOR,
    ONION_DISP,
    POT,
    SERVE,
    TERRAIN_CHARS,
    TOMATO_DISP,
    Layout,
)
from mesh.env.state import DISH, NOTHING, ONION, SOUP, TOMATO, GameState

__all__ = ["FRAME", "HATS", "frames", "terrain_frame", "soup_frame", "object_frame", "chef_frames",
           "compose", "atlas", "hat_colours", "palette"]

FRAME = 15  # pixels per cell in the atlases
ATLASES = ("terrain", "objects", "soups", "chefs")
HATS = ("blue", "green")  # chef 0, chef 1
DIRECTION_FRAMES = ("NORTH", "SOUTH", "EAST", "WEST")  # in mesh's orientation order (layout.DIRECTIONS)
TERRAIN_FRAMES = {FLOOR: "floor", COUNTER: "counter", ONION_DISP: "onions", TOMATO_DISP: "tomatoes",
                  DISH_DISP: "dishes", SERVE: "serve", POT: "pot"}
OBJECT_FRAMES = {ONION: "onion", TOMATO: "tomato", DISH: "dish"}


def _index(meta: dict) -> list[tuple[str, dict]]:
    """(name, frame rectangle) of a TexturePacker index: its hash form or its ``textures`` list form."""
    if "frames" in meta:
        items = meta["frames"].items()
    else:
        items = ((f["filename"], f) for t in meta["textures"] for f in t["frames"])
    return [(name.removesuffix(".png"), f["frame"]) for name, f in items]


@lru_cache(maxsize=1)
def frames() -> dict[str, Image.Image]:
    """Every frame of the four atlases as a 15 x 15 RGBA image, by name (``'EAST-onion'``, ``'pot'``, ...)."""
    folder = resources.files("mesh.env") / "graphics"
    out: dict[str, Image.Image] = {}
    for atlas_name in ATLASES:
        meta = json.loads((folder / f"{atlas_name}.json").read_text())
        with resources.as_file(folder / f"{atlas_name}.png") as path, Image.open(path) as sheet:
            sheet = sheet.convert("RGBA")
            for name, r in _index(meta):
                out[name] = sheet.crop((r["x"], r["y"], r["x"] + r["w"], r["y"] + r["h"]))
    return out


def terrain_frame(ch: str) -> str:
    """The terrain frame of a layout character (``'X'`` -> ``'counter'``)."""
    return TERRAIN_FRAMES[TERRAIN_CHARS[ch]]


def soup_frame(status: str, n_onions: int, n_tomatoes: int) -> str:
    """``'soup_<idle|cooked|done>_tomato_T_onion_O'``; a soup of no ingredient is drawn as one onion's."""
    if n_onions + n_tomatoes == 0:
        n_onions = 1
    return f"soup_{status}_tomato_{min(3, n_tomatoes)}_onion_{min(3, n_onions)}"


def object_frame(layout: Layout, code: int, nums, in_pot: bool) -> str:
    """The frame of an object (``code`` from mesh.env.state; ``nums`` its soup's onions, tomatoes, tick)."""
    if code != SOUP:
        return OBJECT_FRAMES[code]
    n_on, n_tom, tick = (int(v) for v in nums)
    if not in_pot:
        return soup_frame("done", n_on, n_tom)
    ready = tick >= 0 and tick >= int(layout.cook_time[min(3, n_on), min(3, n_tom)])
    return soup_frame("cooked" if ready else "idle", n_on, n_tom)


def chef_frames(player: int, ori: int, held: int, held_soup=None) -> tuple[str, str]:
    """(body, hat) frames of chef ``player`` facing ``ori`` and holding ``held``."""
    direction = DIRECTION_FRAMES[ori]
    body = direction
    if held == SOUP:
        body += "-soup-onion" if held_soup is None or int(held_soup[0]) > 0 else "-soup-tomato"
    elif held != NOTHING:
        body += "-" + OBJECT_FRAMES[held]
    return body, f"{direction}-{HATS[player]}hat"


def compose(layout: Layout, state: GameState, game: int = 0) -> Image.Image:
    """Game ``game`` of ``state`` as an RGBA image of 15 pixels per cell (Overcooked-AI's art, unscaled)."""
    art = frames()
    img = Image.new("RGBA", (layout.width * FRAME, layout.height * FRAME), (0, 0, 0, 0))

    def put(name: str, cell: int) -> None:
        x, y = layout.xy(cell)
        img.alpha_composite(art[name], (x * FRAME, y * FRAME))

    for y, row in enumerate(layout.grid):
        for x, ch in enumerate(row):
            put(terrain_frame(ch), y * layout.width + x)
    obj, soup = state.obj[game], state.soup[game]
    for c in np.flatnonzero(obj):
        put(object_frame(layout, int(obj[c]), soup[c], layout.terrain[c] == POT), int(c))
    for p in range(2):
        body, hat = chef_frames(p, int(state.ori[game, p]), int(state.held[game, p]), state.held_soup[game, p])
        put(body, int(state.pos[game, p]))
        put(hat, int(state.pos[game, p]))
    return img


@lru_cache(maxsize=1)
def hat_colours() -> tuple[tuple[int, int, int], ...]:
    """The main colour of each chef's hat (RGB), for a HUD or a legend."""
    out = []
    for hat in HATS:
        px = np.asarray(frames()[f"SOUTH-{hat}hat"])
        opaque = px[px[:, :, 3] > 0][:, :3]
        colours, counts = np.unique(opaque, axis=0, return_counts=True)
        out.append(tuple(int(v) for v in colours[int(np.argmax(counts))]))
    return tuple(out)


@lru_cache(maxsize=1)
def palette() -> tuple[tuple[int, int, int], ...]:
    """Every opaque colour the frames use (RGB), most used first: the fixed part of a GIF's palette."""
    px = np.concatenate([np.asarray(im).reshape(-1, 4) for im in frames().values()])
    colours, counts = np.unique(px[px[:, 3] == 255][:, :3], axis=0, return_counts=True)
    return tuple(tuple(int(v) for v in colours[i]) for i in np.argsort(-counts, kind="stable"))


@lru_cache(maxsize=1)
def atlas() -> tuple[Image.Image, dict]:
    """All frames in one RGBA sheet, and its index for the study's browser kitchen.

    The index: ``{"tile": 15, "columns", "frames": {name: [x, y]}, "terrain": {layout char: frame},
    "directions", "hats", "hat_colours": ["#rrggbb", ...]}``.
    """
    art = frames()
    columns = 16
    rows = -(-len(art) // columns)
    sheet = Image.new("RGBA", (columns * FRAME, rows * FRAME), (0, 0, 0, 0))
    index: dict[str, list[int]] = {}
    for k, (name, im) in enumerate(sorted(art.items())):
        x, y = (k % columns) * FRAME, (k // columns) * FRAME
        sheet.paste(im, (x, y))
        index[name] = [x, y]
    meta = {"tile": FRAME, "columns": columns, "frames": index,
            "terrain": {ch: terrain_frame(ch) for ch in TERRAIN_CHARS},
            "directions": list(DIRECTION_FRAMES), "hats": list(HATS),
            "hat_colours": ["#" + "".join(f"{v:02x}" for v in c) for c in hat_colours()]}
    return sheet, meta
