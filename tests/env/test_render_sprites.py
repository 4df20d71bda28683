"""The kitchen is Overcooked-AI's pixel art: the frames for each part of a state, and the one-sheet
atlas the study page composes its kitchen from, which gives render_png's image of the same state."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from mesh.env import sprites
from mesh.env.engine import Engine
from mesh.env.render import render_png
from mesh.env.state import DISH, NOTHING, ONION, SOUP, TOMATO


def _compose_from_atlas(layout, state) -> np.ndarray:
    """A kitchen composed from the atlas sheet by its index only, as the page's game.js does."""
    sheet, meta = sprites.atlas()
    t = meta["tile"]
    img = Image.new("RGBA", (layout.width * t, layout.height * t))

    def put(name: str, cell: int) -> None:
        x0, y0 = meta["frames"][name]
        x, y = layout.xy(cell)
        img.alpha_composite(sheet.crop((x0, y0, x0 + t, y0 + t)), (x * t, y * t))

    for y, row in enumerate(layout.grid):
        for x, ch in enumerate(row):
            put(meta["terrain"][ch], y * layout.width + x)
    for cell in np.flatnonzero(state.obj[0]):
        put(sprites.object_frame(layout, int(state.obj[0, cell]), state.soup[0, cell],
                                 layout.grid[cell // layout.width][cell % layout.width] == "P"), int(cell))
    for p in range(2):
        direction = meta["directions"][int(state.ori[0, p])]
        held = {NOTHING: "", ONION: "-onion", TOMATO: "-tomato", DISH: "-dish", SOUP: "-soup-onion"}
        put(direction + held[int(state.held[0, p])], int(state.pos[0, p]))
        put(f"{direction}-{meta['hats'][p]}hat", int(state.pos[0, p]))
    return np.asarray(img.convert("RGB")).astype(int)


def _state(name: str):
    eng = Engine(name)
    state = eng.reset(1)
    pot = int(eng.layout.pot_cells[0])
    state.obj[0, pot] = SOUP
    state.soup[0, pot] = (2, 0, -1)  # two onions waiting: no timer
    state.held[0, 0], state.held[0, 1] = ONION, SOUP
    state.held_soup[0, 1] = (3, 0, 20)
    return eng.layout, state


@pytest.mark.parametrize("layout", ["cramped_room", "counter_circuit"])
def test_a_kitchen_from_the_atlas_is_render_pngs(layout):
    lay, state = _state(layout)
    ref = np.asarray(render_png(lay, state, scale=sprites.FRAME)).astype(int)
    got = _compose_from_atlas(lay, state)
    assert np.array_equal(got, ref)
    # enlarged by 4 without smoothing: every 4 x 4 block is one atlas pixel
    big = np.asarray(render_png(lay, state, scale=4 * sprites.FRAME)).astype(int)
    assert np.array_equal(big[::4, ::4], ref) and np.array_equal(big[3::4, 3::4], ref)
    # a different state does not match (the comparison can fail)
    state.pos[0, 0] = state.pos[0, 1]
    assert not np.array_equal(_compose_from_atlas(lay, state), ref)


def test_frames_follow_overcooked_ais_naming():
    lay, _ = _state("cramped_room")
    assert sprites.chef_frames(0, 2, NOTHING) == ("EAST", "EAST-bluehat")
    assert sprites.chef_frames(1, 0, SOUP, (0, 3, 20)) == ("NORTH-soup-tomato", "NORTH-greenhat")
    assert sprites.object_frame(lay, SOUP, (3, 0, 5), in_pot=True) == "soup_idle_tomato_0_onion_3"
    assert sprites.object_frame(lay, SOUP, (3, 0, 20), in_pot=True) == "soup_cooked_tomato_0_onion_3"
    assert sprites.object_frame(lay, SOUP, (1, 2, 20), in_pot=False) == "soup_done_tomato_2_onion_1"
    names = set(sprites.frames())
    needed = {sprites.soup_frame(s, on, n - on) for s in ("idle", "cooked", "done") for n in (1, 2, 3)
              for on in range(n + 1)}
    needed |= {b for p in range(2) for o in range(4) for h in (NOTHING, ONION, TOMATO, DISH, SOUP)
               for b in sprites.chef_frames(p, o, h)}
    assert needed <= names and all(im.size == (15, 15) for im in sprites.frames().values())
    _, meta = sprites.atlas()
    assert set(meta["frames"]) == names and set(meta["terrain"].values()) <= names
    assert len(meta["hat_colours"]) == 2 and meta["hat_colours"][0] != meta["hat_colours"][1]


def test_a_cooking_pot_shows_its_tick_and_a_ready_one_its_soup():
    lay, state = _state("cramped_room")
    pot = int(lay.pot_cells[0])
    x, y = lay.xy(pot)
    s = 60
    crops = []
    for tick in (-1, 7, 20):
        state.soup[0, pot] = (3, 0, tick)
        img = np.asarray(render_png(lay, state, scale=s)).astype(int)
        crops.append(img[y * s:(y + 1) * s, x * s:(x + 1) * s])
    red = [int(((c[:, :, 0] > 200) & (c[:, :, 1] < 60) & (c[:, :, 2] < 60)).sum()) for c in crops]
    assert red[0] == 0 and red[1] > 20  # no timer while waiting; a red tick while cooking
    assert not np.array_equal(crops[1], crops[2]) and not np.array_equal(crops[0], crops[1])
