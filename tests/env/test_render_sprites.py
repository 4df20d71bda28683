"""The sprite atlas (the browser kitchen's art) is render_png's art: a kitchen composed from its tiles,
as the study page does, matches render_png's image of the same state."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from mesh.env.engine import Engine
from mesh.env.render import POT_LEVELS, render_png, sprite_atlas
from mesh.env.state import ONION, SOUP

TERRAIN = {" ": "floor", "1": "floor", "2": "floor", "X": "counter", "O": "onion_crate", "T": "tomato_crate",
           "D": "dish_stack", "S": "serve", "P": "pot"}


def _compose(layout, state, tile: int) -> np.ndarray:
    atlas, meta = sprite_atlas(tile)
    img = Image.new("RGBA", (layout.width * tile, layout.height * tile))

    def put(name: str, cell: int) -> None:
        c, r = meta["sprites"][name]
        x, y = layout.xy(cell)
        sprite = atlas.crop((c * tile, r * tile, (c + 1) * tile, (r + 1) * tile))
        img.alpha_composite(sprite, (x * tile, y * tile))

    for y, row in enumerate(layout.grid):
        for x, ch in enumerate(row):
            put(TERRAIN[ch], y * layout.width + x)
    for cell in np.flatnonzero(state.obj[0]):
        on, tom, tick = (int(v) for v in state.soup[0, cell])
        if layout.grid[cell // layout.width][cell % layout.width] == "P":
            cook = int(layout.cook_time[on, tom])
            level = -1 if tick < 0 else POT_LEVELS if tick >= cook else POT_LEVELS * tick // cook
            put(f"pot_{on}{tom}_{level}", int(cell))
    for p in range(2):
        put(f"chef{p}_{int(state.ori[0, p])}", int(state.pos[0, p]))
    return np.asarray(img.convert("RGB")).astype(int)


@pytest.mark.parametrize("layout", ["cramped_room", "counter_circuit"])
def test_a_kitchen_from_sprites_matches_render_png(layout):
    eng = Engine(layout)
    state = eng.reset(1)
    pot = int(eng.layout.pot_cells[0])
    state.obj[0, pot] = SOUP
    state.soup[0, pot] = (3, 0, 7)  # cooking, 7 of 20 ticks
    tile = 64
    ref = np.asarray(render_png(eng.layout, state, scale=tile).convert("RGB")).astype(int)
    got = _compose(eng.layout, state, tile)
    assert got.shape == ref.shape
    assert np.abs(got - ref).mean() < 2.0
    # ... and a different state does not match as well (the comparison can fail).
    state.pos[0, 0] = state.pos[0, 1]
    state.obj[0, pot] = ONION
    assert np.abs(_compose(eng.layout, state, tile) - ref).mean() > np.abs(got - ref).mean() + 0.5


def test_the_atlas_indexes_every_sprite_the_page_draws():
    _, meta = sprite_atlas(32)
    names = set(meta["sprites"])
    assert set(TERRAIN.values()) | {"onion", "tomato", "dish", "soup_30", "soup_12"} <= names
    assert {f"chef{p}_{o}" for p in range(2) for o in range(4)} <= names
    assert {f"held_soup_21_{o}" for o in range(4)} <= names
    assert {f"pot_30_{k}" for k in range(-1, POT_LEVELS + 1)} <= names
    assert len(meta["players"]) == 2 and meta["palette"]["floor"].startswith("#")
