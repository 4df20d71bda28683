"""Tests for mesh.env.render: the text grid, PNG drawing and GIF writing."""

from __future__ import annotations

import os

import numpy as np
import pytest
from PIL import Image

from mesh.env import Engine, load_layout, sprites, state_from_dict
from mesh.env.render import (
    PALETTE,
    caption_layout,
    default_caption,
    render_ascii,
    render_gif,
    render_png,
    rollout,
    soup_status,
)
from mesh.env.state import DISH, ONION, SOUP


@pytest.fixture(scope="module")
def layout():
    return load_layout("cramped_room")  # XXPXX / O  2O / X1  X / XDXSX


@pytest.fixture()
def hand_state(layout):
    """Chef 0 holds cooked soup facing east, chef 1 holds a dish facing west; the pot cooks 3 onions."""
    d = {"players": [
        {"position": [1, 2], "orientation": [1, 0],
         "held_object": {"name": "soup", "position": [1, 2], "_ingredients": ["onion"] * 3, "cooking_tick": 20}},
        {"position": [3, 1], "orientation": [-1, 0], "held_object": {"name": "dish", "position": [3, 1]}}],
        "objects": [
            {"name": "soup", "position": [2, 0], "_ingredients": ["onion"] * 3, "cooking_tick": 7},
            {"name": "onion", "position": [0, 2]},
            {"name": "dish", "position": [4, 0]}],
        "timestep": 12}
    return state_from_dict(d, layout)


def _cell_token(text: str, x: int, y: int) -> str:
    row = text.splitlines()[1 + y]  # line 0 is the header
    return row[3 * x: 3 * x + 3]


def test_ascii_places_chefs_objects_and_pots(layout, hand_state):
    text = render_ascii(layout, hand_state)
    lines = text.splitlines()
    assert lines[0] == "cramped_room  t=12"
    assert all(len(r) == 3 * layout.width for r in lines[1:1 + layout.height])
    assert _cell_token(text, 1, 2) == "0→s"
    assert _cell_token(text, 3, 1) == "1←d"
    assert _cell_token(text, 2, 0) == "P3~"
    assert _cell_token(text, 0, 2) == "XoX"
    assert _cell_token(text, 4, 0) == "XdX"
    assert _cell_token(text, 0, 1) == "[O]"
    assert _cell_token(text, 1, 3) == "[D]"
    assert _cell_token(text, 3, 3) == "[S]"
    assert _cell_token(text, 2, 3) == "XXX"
    assert _cell_token(text, 2, 1) == "   "
    assert "pot (2,0): 3 onions, cooking 7/20" in lines
    assert "chef 0 (1,2) facing east, holding soup (3 onions, ready)" in lines
    assert "chef 1 (3,1) facing west, holding a dish" in lines
    assert lines[-1].startswith("legend:")


def test_ascii_plain_arrows_ready_and_empty_pots(layout, hand_state):
    s = hand_state.copy()
    s.soup[0, layout.cell(2, 0), 2] = 20
    s.ori[0] = [0, 1]
    text = render_ascii(layout, s, unicode=False)
    assert _cell_token(text, 2, 0) == "P3!"
    assert _cell_token(text, 1, 2) == "0^s"
    assert _cell_token(text, 3, 1) == "1vd"
    assert text.isascii()
    s.obj[0, layout.cell(2, 0)] = 0
    assert _cell_token(render_ascii(layout, s), 2, 0) == "P0 "


def test_ascii_is_deterministic_and_tracks_engine(layout):
    eng = Engine(layout)
    s = eng.reset()
    a = render_ascii(layout, s)
    assert a == render_ascii(layout, s.copy())
    assert _cell_token(a, 1, 2) == "0↑ " and _cell_token(a, 3, 1) == "1↑ "
    eng.step(s, np.array([[3, 2]]))  # chef 0 turns west (counter), chef 1 turns east (dispenser)
    eng.step(s, np.array([[4, 5]]))  # chef 1 takes an onion
    b = render_ascii(layout, s)
    assert _cell_token(b, 1, 2) == "0← " and _cell_token(b, 3, 1) == "1→o"
    with pytest.raises(IndexError):
        render_ascii(layout, s, game=1)


def test_soup_status(layout):
    assert soup_status(layout, (2, 0, -1)) == "idle"
    assert soup_status(layout, (3, 0, 5)) == "cooking"
    assert soup_status(layout, (3, 0, 20)) == "ready"
    assert soup_status(layout, (3, 0, 33)) == "ready"


def _centre(img: Image.Image, x: int, y: int, scale: int) -> tuple[int, int, int]:
    return img.getpixel((x * scale + scale // 2, y * scale + scale // 2))


def test_png_size_and_pixels(layout, hand_state, tmp_path):
    scale = 32
    img = render_png(layout, hand_state, scale=scale)
    assert img.mode == "RGB" and img.size == (layout.width * scale, layout.height * scale)
    floor = _centre(img, 2, 2, scale)
    assert floor == sprites.frames()["floor"].getpixel((7, 7))[:3]  # Overcooked-AI's floor tile
    assert _centre(img, 1, 2, scale) != floor  # chef 0
    assert _centre(img, 3, 1, scale) != floor  # chef 1
    assert _centre(img, 2, 0, scale) != floor  # pot
    # each chef wears its own hat: blue on chef 0's cell, green on chef 1's, never the other way
    px = np.asarray(img)
    for p, (x, y) in enumerate([(1, 2), (3, 1)]):
        cell = px[y * scale:(y + 1) * scale, x * scale:(x + 1) * scale].reshape(-1, 3)
        for q, colour in enumerate(sprites.hat_colours()):
            n = int((cell == colour).all(axis=1).sum())
            assert (n > scale) if p == q else (n == 0), (p, q, n)
    # caption band and file output
    path = tmp_path / "out" / "state.png"
    capped = render_png(layout, hand_state, scale=scale, path=path, caption=default_caption(hand_state, 0, 40))
    assert capped.size[0] == layout.width * scale and capped.size[1] > layout.height * scale
    with Image.open(path) as saved:
        assert saved.size == capped.size and saved.format == "PNG"
    assert sorted(p.name for p in path.parent.iterdir()) == ["state.png"]
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_png_changes_with_state(layout, hand_state):
    base = np.asarray(render_png(layout, hand_state, scale=24))
    assert np.array_equal(base, np.asarray(render_png(layout, hand_state.copy(), scale=24)))
    ready = hand_state.copy()
    ready.soup[0, layout.cell(2, 0), 2] = 20
    diff = np.any(np.asarray(render_png(layout, ready, scale=24)) != base, axis=2)
    ys, xs = np.nonzero(diff)
    # only the pot's cell changes (up to 3 px of antialiasing bleed)
    assert diff.any() and xs.min() >= 2 * 24 - 3 and xs.max() < 3 * 24 + 3 and ys.max() < 24 + 3
    empty = hand_state.copy()
    empty.held[0] = 0
    assert not np.array_equal(np.asarray(render_png(layout, empty, scale=24)), base)
    with pytest.raises(ValueError):
        render_png(layout, hand_state, scale=4)


def test_every_object_draws(layout, hand_state):
    s = hand_state.copy()
    counter = layout.cell(4, 0)
    images = []
    for code in (ONION, 2, DISH, SOUP):
        s.obj[0, counter] = code
        s.soup[0, counter] = (3, 0, 20) if code == SOUP else (0, 0, 0)
        images.append(np.asarray(render_png(layout, s, scale=16))[:16, 64:80].copy())
    for i in range(len(images)):
        for j in range(i):
            assert not np.array_equal(images[i], images[j])


def test_rollout_and_gif_frames(layout, tmp_path):
    eng = Engine(layout)
    rng = np.random.default_rng(1)
    acts = rng.integers(0, 6, size=(12, 2))
    frames, scores = rollout(layout, eng.reset(), acts)
    assert frames.n == 13 and scores.shape == (13,) and frames.t.tolist() == list(range(13))
    check = eng.reset()
    for a in acts:
        eng.step(check, a[None])
    assert check.equals(frames.select(12))

    path = tmp_path / "trial.gif"
    out = render_gif(layout, frames, path, fps=10, scores=scores, scale=16)
    assert out == path
    with Image.open(path) as gif:
        assert gif.n_frames == 13 and gif.size[0] == layout.width * 16 and gif.is_animated
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trial.gif"]  # no temporary files left

    # a list of single-game states, with a stride: frames 0, 3, 6, 9, 12
    states = [frames.select(i) for i in range(frames.n)]
    render_gif(layout, states, path, stride=3, scale=16, captions=[f"step {i}" for i in range(13)])
    with Image.open(path) as gif:
        assert gif.n_frames == 5
    render_gif(layout, states[:1], path, scale=16)
    with Image.open(path) as gif:
        assert gif.n_frames == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trial.gif"]


def test_gif_failure_leaves_nothing(layout, tmp_path):
    frames, _ = rollout(layout, Engine(layout).reset(), np.zeros((3, 2), int))
    path = tmp_path / "bad.gif"
    with pytest.raises(ValueError):
        render_gif(layout, frames, path, captions=["only one"])
    with pytest.raises(ValueError):
        render_gif(layout, [], path)
    with pytest.raises(ValueError):
        render_gif(layout, frames, path, stride=0)
    assert list(tmp_path.iterdir()) == []


def _text_box(img: Image.Image, top: int) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of the caption text's pixels (darker than the band) below row ``top``."""
    band = np.asarray(img.convert("L"))[top + 2:]  # below the separating line
    ys, xs = np.nonzero(band < 160)
    return int(xs.min()), int(ys.min()) + top + 2, int(xs.max()), int(ys.max()) + top + 2


@pytest.mark.parametrize("scale", [16, 40, 64, 128])
def test_caption_fits_the_frame(layout, hand_state, scale):
    caption = "cramped_room-train-3  step 1200  score 110"
    img = render_png(layout, hand_state, scale=scale, caption=caption)
    kitchen = layout.height * scale
    x0, y0, x1, y1 = _text_box(img, kitchen)
    # the text lies inside the band on every side: nothing is cut off at the right or bottom edge
    assert 0 < x0 and x1 < img.width - 1 and kitchen < y0 and y1 < img.height - 1
    fit = caption_layout([caption], img.width, scale)
    lines = fit.lines[0]
    assert "".join("".join(line.split()) for line in lines) == "".join(caption.split())  # no text dropped
    if scale >= 40:  # room enough to break only between fields: trial, step and score each stay whole
        assert all(part in lines or any(part in line for line in lines)
                   for part in ("cramped_room-train-3", "step 1200", "score 110"))
    assert img.height == kitchen + fit.band
    # all of the caption's ink is in the band: as much as the caption drawn alone on a wide canvas
    from PIL import ImageDraw

    from mesh.env.render import _font

    wide = Image.new("L", (4000, 200), 255)
    ImageDraw.Draw(wide).text((10, 100), caption, fill=PALETTE["caption_text"][0], font=_font(fit.font_size), anchor="lm")
    ink_alone = int((np.asarray(wide) < 160).sum())
    ink_band = int((np.asarray(img.convert("L"))[kitchen + 2:] < 160).sum())
    assert abs(ink_band - ink_alone) < 0.05 * ink_alone, (ink_band, ink_alone)


def test_scale_sets_the_size_and_gif_frames_share_one_caption_band(layout, hand_state, tmp_path):
    small = render_png(layout, hand_state, scale=16, caption="t = 1")
    big = render_png(layout, hand_state, scale=48, caption="t = 1")
    assert big.width == 3 * small.width == layout.width * 48 and big.height > 2 * small.height
    frames, _ = rollout(layout, Engine(layout).reset(), np.zeros((3, 2), int))
    caps = ["short", "a much longer caption  step 1000  score 12345", "mid  step 2"]
    for scale in (16, 40):
        path = render_gif(layout, frames.select(np.arange(3)), tmp_path / f"s{scale}.gif", scale=scale,
                          captions=caps)
        fit = caption_layout(caps, layout.width * scale, scale)
        with Image.open(path) as gif:
            assert gif.size == (layout.width * scale, layout.height * scale + fit.band) and gif.n_frames == 3
            gif.seek(1)  # the longest caption: all of it inside the frame
            x0, _, x1, y1 = _text_box(gif.convert("RGB"), layout.height * scale)
            assert 0 < x0 and x1 < gif.width - 1 and y1 < gif.height - 1
