"""Rendering game states: a plain-text grid, a PNG drawn with Pillow, and animated GIFs of trials.

Everything is drawn by this module (no sprite assets), deterministically: the same state gives the
same text and the same pixels. Quick start::

    from mesh.env import Engine
    from mesh.env.render import render_ascii, render_png, render_gif, rollout

    eng = Engine("cramped_room")
    state = eng.reset()
    print(render_ascii(eng.layout, state))
    render_png(eng.layout, state, path="state.png")
    frames, scores = rollout(eng.layout, state, actions)          # actions: (T, 2)
    render_gif(eng.layout, frames, "trial.gif", scores=scores, fps=8)
"""

from __future__ import annotations

import importlib.util
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from mesh.env.layout import (
    COUNTER,
    DIRECTIONS,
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
from mesh.paths import atomic_write

__all__ = ["render_ascii", "render_png", "render_gif", "rollout", "default_caption", "caption_layout", "soup_status"]

# --------------------------------------------------------------------------------------------------
# Shared helpers
# --------------------------------------------------------------------------------------------------

DIRECTION_NAMES = ("north", "south", "east", "west")
ARROWS_UNICODE = ("↑", "↓", "→", "←")
ARROWS_ASCII = ("^", "v", ">", "<")
OBJECT_CHARS = {NOTHING: " ", ONION: "o", TOMATO: "t", DISH: "d", SOUP: "s"}


def soup_status(layout: Layout, nums) -> str:
    """``'idle'``, ``'cooking'`` or ``'ready'`` for a soup's (onions, tomatoes, tick)."""
    n_on, n_tom, tick = (int(v) for v in nums)
    if tick < 0 or n_on + n_tom == 0:
        return "idle"
    return "ready" if tick >= int(layout.cook_time[n_on, n_tom]) else "cooking"


def _cook_fraction(layout: Layout, nums) -> float:
    n_on, n_tom, tick = (int(v) for v in nums)
    cook = int(layout.cook_time[n_on, n_tom])
    if tick < 0:
        return 0.0
    return 1.0 if cook <= 0 else min(1.0, tick / cook)


def _describe_soup(layout: Layout, nums) -> str:
    n_on, n_tom, tick = (int(v) for v in nums)
    parts = []
    if n_on:
        parts.append(f"{n_on} onion" + ("s" if n_on > 1 else ""))
    if n_tom:
        parts.append(f"{n_tom} tomato" + ("es" if n_tom > 1 else ""))
    status = soup_status(layout, nums)
    if status == "cooking":
        status = f"cooking {tick}/{int(layout.cook_time[n_on, n_tom])}"
    return ", ".join(parts or ["empty"]) + f", {status}"


def _save(path: str | Path, save) -> Path:
    """Atomically write ``path`` through ``save(tmp_path)``, with the usual permissions (0666 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)

    def write(tmp: Path) -> None:
        save(tmp)
        os.chmod(tmp, 0o666 & ~mask)

    return atomic_write(Path(path), write)


def _check_game(state: GameState, game: int) -> None:
    if not 0 <= game < state.n:
        raise IndexError(f"game {game} is out of range for a batch of {state.n} games.")


# --------------------------------------------------------------------------------------------------
# ASCII
# --------------------------------------------------------------------------------------------------

_TERRAIN_TOKENS = {FLOOR: "   ", COUNTER: "XXX", ONION_DISP: "[O]", TOMATO_DISP: "[T]",
                   DISH_DISP: "[D]", SERVE: "[S]"}


def _ascii_legend(arrows: Sequence[str]) -> str:
    return (f"legend: XXX counter, XoX counter holding an object, [O] [T] [D] onion/tomato/dish dispenser, "
            f"[S] serving window, Pn~ pot with n items (' ' idle, ~ cooking, ! ready), "
            f"1{arrows[0]}o chef 1 facing {DIRECTION_NAMES[0]} holding o; "
            f"o onion, t tomato, d dish, s soup")


def render_ascii(layout: Layout, state: GameState, game: int = 0, unicode: bool = True) -> str:
    """The kitchen of one game as text: 3 characters per cell, then pot/soup/chef details and a legend.

    Cells: ``XXX`` counter (``XoX`` with an onion on it), ``[O]``/``[T]``/``[D]`` dispensers, ``[S]``
    serving window, ``P3~`` a pot with 3 items cooking (``' '`` idle, ``!`` ready), ``1↑d`` chef 1
    facing north holding a dish. ``unicode=False`` draws the facing as ``^ v > <``.
    """
    _check_game(state, game)
    arrows = ARROWS_UNICODE if unicode else ARROWS_ASCII
    terrain = layout.terrain
    obj = state.obj[game]
    soup = state.soup[game]
    chefs = {int(state.pos[game, p]): p for p in range(2)}
    rows = []
    for y in range(layout.height):
        row = []
        for x in range(layout.width):
            c = layout.cell(x, y)
            kind = int(terrain[c])
            if c in chefs:
                p = chefs[c]
                tok = f"{p + 1}{arrows[int(state.ori[game, p])]}{OBJECT_CHARS[int(state.held[game, p])]}"
            elif kind == POT:
                if obj[c] == SOUP:
                    n = int(soup[c, 0] + soup[c, 1])
                    mark = {"idle": " ", "cooking": "~", "ready": "!"}[soup_status(layout, soup[c])]
                    tok = f"P{n}{mark}"
                else:
                    tok = "P0 "
            elif kind == COUNTER and obj[c] != NOTHING:
                tok = f"X{OBJECT_CHARS[int(obj[c])]}X"
            else:
                tok = _TERRAIN_TOKENS[kind]
            row.append(tok)
        rows.append("".join(row))
    lines = [f"{layout.name}  t={int(state.t[game])}", *rows]
    for c in layout.pot_cells:
        if obj[c] == SOUP:
            x, y = layout.xy(int(c))
            lines.append(f"pot ({x},{y}): {_describe_soup(layout, soup[c])}")
    for c in np.flatnonzero(obj == SOUP):
        if terrain[c] != POT:
            x, y = layout.xy(int(c))
            lines.append(f"soup on counter ({x},{y}): {_describe_soup(layout, soup[c])}")
    for p in range(2):
        x, y = layout.xy(int(state.pos[game, p]))
        h = int(state.held[game, p])
        what = {NOTHING: "nothing", ONION: "an onion", TOMATO: "a tomato", DISH: "a dish"}.get(h, "")
        if h == SOUP:
            what = f"soup ({_describe_soup(layout, state.held_soup[game, p])})"
        lines.append(f"chef {p + 1} ({x},{y}) facing {DIRECTION_NAMES[int(state.ori[game, p])]}, holding {what}")
    lines.append(_ascii_legend(arrows))
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------
# PNG
# --------------------------------------------------------------------------------------------------

SUPERSAMPLE = 3  # draw at 3x and downsample with a Lanczos filter for smooth edges (GIFs use 2x)

PALETTE = {
    "floor": (240, 236, 228), "floor_line": (226, 220, 208),
    "counter_side": (163, 138, 108), "counter_top": (205, 184, 153), "counter_edge": (140, 116, 88),
    "crate": (122, 93, 63), "crate_edge": (88, 64, 40), "crate_slat": (139, 108, 75),
    "onion": (238, 196, 104), "onion_edge": (168, 122, 44), "sprout": (96, 150, 70),
    "tomato": (221, 70, 58), "tomato_edge": (150, 38, 30), "stem": (70, 140, 60),
    "dish": (252, 252, 250), "dish_edge": (150, 150, 150), "dish_inner": (232, 232, 228),
    "soup_onion": (236, 160, 52), "soup_tomato": (214, 72, 48),
    "pot": (62, 65, 70), "pot_edge": (34, 36, 40), "pot_inner": (92, 96, 102), "pot_handle": (48, 50, 54),
    "bar_bg": (60, 55, 50), "bar_cook": (245, 166, 35), "bar_ready": (64, 168, 84),
    "serve_bg": (58, 84, 96), "serve_edge": (36, 54, 64), "cloche": (214, 222, 228), "cloche_edge": (150, 164, 174),
    "shadow": (214, 208, 196),
    "hat": (255, 255, 255), "hat_edge": (190, 190, 190),
    "caption_bg": (255, 255, 255), "caption_text": (40, 40, 40), "caption_line": (210, 205, 196),
}
PLAYER_COLOURS = ((47, 111, 176), (196, 72, 132))  # blue, magenta: distinct under colour blindness
PLAYER_DARK = ((30, 74, 120), (136, 44, 90))


def _font_path() -> str | None:
    """DejaVu Sans Bold shipped with matplotlib (a dependency), found without importing matplotlib."""
    spec = importlib.util.find_spec("matplotlib")
    if spec is None or not spec.submodule_search_locations:
        return None
    for root in spec.submodule_search_locations:
        path = Path(root) / "mpl-data" / "fonts" / "ttf" / "DejaVuSans-Bold.ttf"
        if path.is_file():
            return str(path)
    return None


@lru_cache(maxsize=32)
def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    path = _font_path()
    if path is not None:
        return ImageFont.truetype(path, size)
    return ImageFont.load_default(size=size)


def _circle(d: ImageDraw.ImageDraw, cx: float, cy: float, r: float, fill, outline=None, width: float = 0) -> None:
    d.ellipse((cx - r, cy - r, cx + r, cy + r), fill=fill, outline=outline,
              width=max(1, round(width)) if outline is not None else 0)


def _onion(d: ImageDraw.ImageDraw, cx: float, cy: float, r: float) -> None:
    d.polygon([(cx - r * 0.22, cy - r * 0.8), (cx, cy - r * 1.35), (cx + r * 0.22, cy - r * 0.8)],
              fill=PALETTE["sprout"])
    _circle(d, cx, cy, r, PALETTE["onion"], PALETTE["onion_edge"], r * 0.16)
    d.arc((cx - r * 0.55, cy - r * 0.9, cx + r * 0.55, cy + r * 0.9), 250, 290, fill=PALETTE["onion_edge"],
          width=max(1, round(r * 0.1)))


def _tomato(d: ImageDraw.ImageDraw, cx: float, cy: float, r: float) -> None:
    _circle(d, cx, cy, r, PALETTE["tomato"], PALETTE["tomato_edge"], r * 0.16)
    for ang in (-90, -30, -150):
        a = math.radians(ang)
        d.line((cx, cy - r * 0.55, cx + math.cos(a) * r * 0.5, cy - r * 0.55 + math.sin(a) * r * 0.35),
               fill=PALETTE["stem"], width=max(1, round(r * 0.22)))
    _circle(d, cx, cy - r * 0.55, r * 0.14, PALETTE["stem"])


def _dish(d: ImageDraw.ImageDraw, cx: float, cy: float, r: float, fill=None) -> None:
    _circle(d, cx, cy, r, PALETTE["dish"], PALETTE["dish_edge"], r * 0.12)
    _circle(d, cx, cy, r * 0.68, fill or PALETTE["dish_inner"])


def _soup_colour(n_on: int, n_tom: int) -> tuple[int, int, int]:
    total = max(1, n_on + n_tom)
    a, b = PALETTE["soup_onion"], PALETTE["soup_tomato"]
    return tuple(round((a[i] * n_on + b[i] * n_tom) / total) if n_on + n_tom else a[i] for i in range(3))


def _soup(d: ImageDraw.ImageDraw, cx: float, cy: float, r: float, nums) -> None:
    n_on, n_tom = int(nums[0]), int(nums[1])
    _dish(d, cx, cy, r, fill=_soup_colour(n_on, n_tom))
    # small ingredient flecks on top of the soup
    for k, colour in enumerate(["onion"] * n_on + ["tomato"] * n_tom):
        a = math.radians(-90 + 120 * k)
        _circle(d, cx + math.cos(a) * r * 0.32, cy + math.sin(a) * r * 0.32, r * 0.15, PALETTE[colour],
                PALETTE[colour + "_edge"], r * 0.05)


def _object(d: ImageDraw.ImageDraw, code: int, cx: float, cy: float, r: float, nums=None) -> None:
    if code == ONION:
        _onion(d, cx, cy, r * 0.85)
    elif code == TOMATO:
        _tomato(d, cx, cy, r * 0.85)
    elif code == DISH:
        _dish(d, cx, cy, r)
    elif code == SOUP:
        _soup(d, cx, cy, r, nums if nums is not None else (3, 0, 0))


def _counter(d: ImageDraw.ImageDraw, x0: float, y0: float, s: float) -> None:
    d.rectangle((x0, y0, x0 + s, y0 + s), fill=PALETTE["counter_side"])
    m = s * 0.05
    d.rounded_rectangle((x0 + m, y0 + m, x0 + s - m, y0 + s - m * 2.2), radius=s * 0.06,
                        fill=PALETTE["counter_top"], outline=PALETTE["counter_edge"], width=max(1, round(s * 0.015)))


def _crate(d: ImageDraw.ImageDraw, x0: float, y0: float, s: float, item: str) -> None:
    m = s * 0.13
    d.rounded_rectangle((x0 + m, y0 + m, x0 + s - m, y0 + s - m * 1.2), radius=s * 0.05, fill=PALETTE["crate"],
                        outline=PALETTE["crate_edge"], width=max(1, round(s * 0.03)))
    for k in (1, 2):
        yy = y0 + m + (s - 2.2 * m) * k / 3
        d.line((x0 + m * 1.4, yy, x0 + s - m * 1.4, yy), fill=PALETTE["crate_slat"], width=max(1, round(s * 0.02)))
    draw = _onion if item == "onion" else _tomato
    r = s * 0.12
    cx, cy = x0 + s / 2, y0 + s / 2
    for dx, dy in ((-0.17, 0.1), (0.17, 0.1), (0.0, -0.1)):
        draw(d, cx + dx * s, cy + dy * s, r)


def _dish_stack(d: ImageDraw.ImageDraw, x0: float, y0: float, s: float) -> None:
    cx, cy = x0 + s / 2, y0 + s / 2
    for k in range(3):
        _dish(d, cx + (k - 1) * s * 0.05, cy + (1 - k) * s * 0.07, s * 0.28)


def _serve(d: ImageDraw.ImageDraw, x0: float, y0: float, s: float) -> None:
    m = s * 0.12
    d.rounded_rectangle((x0 + m, y0 + m, x0 + s - m, y0 + s - m * 1.2), radius=s * 0.08, fill=PALETTE["serve_bg"],
                        outline=PALETTE["serve_edge"], width=max(1, round(s * 0.03)))
    cx, cy = x0 + s / 2, y0 + s * 0.56
    r = s * 0.24
    d.pieslice((cx - r, cy - r, cx + r, cy + r), 180, 360, fill=PALETTE["cloche"], outline=PALETTE["cloche_edge"],
               width=max(1, round(s * 0.015)))
    d.rounded_rectangle((cx - r * 1.25, cy, cx + r * 1.25, cy + s * 0.05), radius=s * 0.02, fill=PALETTE["cloche"])
    _circle(d, cx, cy - r - s * 0.03, s * 0.04, PALETTE["cloche"])


def _pot_body(d: ImageDraw.ImageDraw, x0: float, y0: float, s: float) -> tuple[float, float, float]:
    cx, cy = x0 + s / 2, y0 + s * 0.44
    r = s * 0.33
    for side in (-1, 1):
        hx = cx + side * r * 1.05
        d.rounded_rectangle((hx - s * 0.08, cy - s * 0.05, hx + s * 0.08, cy + s * 0.05), radius=s * 0.03,
                            fill=PALETTE["pot_handle"])
    _circle(d, cx, cy, r, PALETTE["pot"], PALETTE["pot_edge"], s * 0.025)
    _circle(d, cx, cy, r * 0.78, PALETTE["pot_inner"])
    return cx, cy, r


def _pot_contents(d: ImageDraw.ImageDraw, layout: Layout, x0: float, y0: float, s: float, nums) -> None:
    cx, cy, r = x0 + s / 2, y0 + s * 0.44, s * 0.33
    n_on, n_tom = int(nums[0]), int(nums[1])
    status = soup_status(layout, nums)
    if status != "idle":
        _circle(d, cx, cy, r * 0.78, _soup_colour(n_on, n_tom))
    items = ["onion"] * n_on + ["tomato"] * n_tom
    draw = {"onion": _onion, "tomato": _tomato}
    spots = {1: [(0, 0)], 2: [(-0.4, 0), (0.4, 0)], 3: [(-0.4, 0.25), (0.4, 0.25), (0, -0.38)]}.get(len(items), [])
    for item, (dx, dy) in zip(items, spots, strict=False):
        draw[item](d, cx + dx * r, cy + dy * r + r * 0.08, r * 0.27)
    if status == "idle":
        return
    # progress bar below the pot
    bx0, bx1 = x0 + s * 0.14, x0 + s * 0.86
    by0, by1 = y0 + s * 0.82, y0 + s * 0.92
    d.rounded_rectangle((bx0, by0, bx1, by1), radius=(by1 - by0) / 2, fill=PALETTE["bar_bg"])
    frac = _cook_fraction(layout, nums)
    colour = PALETTE["bar_ready"] if status == "ready" else PALETTE["bar_cook"]
    pad = (by1 - by0) * 0.2
    if frac > 0:
        fx1 = bx0 + pad + (bx1 - bx0 - 2 * pad) * frac
        d.rounded_rectangle((bx0 + pad, by0 + pad, max(fx1, bx0 + pad + (by1 - by0)), by1 - pad),
                            radius=(by1 - by0 - 2 * pad) / 2, fill=colour)
    if status == "ready":
        # a check-mark badge at the top right
        bxc, byc, br = x0 + s * 0.82, y0 + s * 0.17, s * 0.14
        _circle(d, bxc, byc, br, PALETTE["bar_ready"], (255, 255, 255), s * 0.025)
        d.line([(bxc - br * 0.5, byc + br * 0.02), (bxc - br * 0.12, byc + br * 0.4), (bxc + br * 0.52, byc - br * 0.38)],
               fill=(255, 255, 255), width=max(1, round(s * 0.035)), joint="curve")


def _tile_origin(layout: Layout, cell: int, s: float) -> tuple[float, float]:
    x, y = layout.xy(cell)
    return x * s, y * s


@lru_cache(maxsize=16)
def _background(grid: tuple[str, ...], s: int) -> Image.Image:
    """The static kitchen (terrain only), at the supersampled tile size ``s``; cached per grid."""
    h, w = len(grid), len(grid[0])
    img = Image.new("RGB", (w * s, h * s), PALETTE["floor"])
    d = ImageDraw.Draw(img)
    lw = max(1, round(s * 0.012))
    for y, row in enumerate(grid):
        for x, ch in enumerate(row):
            kind = TERRAIN_CHARS[ch]
            x0, y0 = x * s, y * s
            if kind == FLOOR:
                d.rectangle((x0, y0, x0 + s - 1, y0 + s - 1), outline=PALETTE["floor_line"], width=lw)
                continue
            _counter(d, x0, y0, s)
            if kind == ONION_DISP:
                _crate(d, x0, y0, s, "onion")
            elif kind == TOMATO_DISP:
                _crate(d, x0, y0, s, "tomato")
            elif kind == DISH_DISP:
                _dish_stack(d, x0, y0, s)
            elif kind == SERVE:
                _serve(d, x0, y0, s)
            elif kind == POT:
                _pot_body(d, x0, y0, s)
    return img


def _chef(d: ImageDraw.ImageDraw, p: int, ori: int, held: int, held_soup, x0: float, y0: float, s: float) -> None:
    cx, cy = x0 + s / 2, y0 + s / 2
    dx, dy = DIRECTIONS[ori]
    r = s * 0.32
    _circle(d, cx + s * 0.03, cy + s * 0.05, r, PALETTE["shadow"])
    # facing pointer: a wedge on the body's edge
    px, py = -dy, dx  # perpendicular
    tip = (cx + dx * r * 1.32, cy + dy * r * 1.32)
    base = r * 0.5
    d.polygon([tip, (cx + dx * r * 0.8 + px * base, cy + dy * r * 0.8 + py * base),
               (cx + dx * r * 0.8 - px * base, cy + dy * r * 0.8 - py * base)], fill=PLAYER_DARK[p])
    _circle(d, cx, cy, r, PLAYER_COLOURS[p], PLAYER_DARK[p], s * 0.03)
    # hands either side of the facing direction
    ang = math.atan2(dy, dx)
    for side in (-1, 1):
        a = ang + side * math.radians(55)
        _circle(d, cx + math.cos(a) * r * 0.98, cy + math.sin(a) * r * 0.98, s * 0.075, PLAYER_DARK[p])
    # chef's hat with the player number
    hr = s * 0.18
    hx, hy = cx - dx * s * 0.04, cy - dy * s * 0.04
    _circle(d, hx, hy, hr, PALETTE["hat"], PALETTE["hat_edge"], s * 0.015)
    font = _font(max(6, round(s * 0.25)))
    d.text((hx, hy), str(p + 1), fill=PLAYER_DARK[p], font=font, anchor="mm")
    if held != NOTHING:
        _object(d, held, cx + dx * r * 1.05, cy + dy * r * 1.05, s * 0.2, held_soup)


def default_caption(state: GameState, game: int = 0, score: float | None = None) -> str:
    """``'t = 12'``, or ``'t = 12   score = 40'`` when a score is given."""
    text = f"t = {int(state.t[game])}"
    if score is not None:
        text += f"   score = {score:g}"
    return text


def _draw_state(layout: Layout, state: GameState, game: int, s: int) -> Image.Image:
    img = _background(layout.grid, s).copy()
    d = ImageDraw.Draw(img)
    obj, soup = state.obj[game], state.soup[game]
    terrain = layout.terrain
    for c in np.flatnonzero(obj):
        x0, y0 = _tile_origin(layout, int(c), s)
        code = int(obj[c])
        if terrain[c] == POT:
            if code == SOUP:
                _pot_contents(d, layout, x0, y0, s, soup[c])
        else:
            _object(d, code, x0 + s / 2, y0 + s * 0.47, s * 0.24, soup[c])
    for p in range(2):
        x0, y0 = _tile_origin(layout, int(state.pos[game, p]), s)
        _chef(d, p, int(state.ori[game, p]), int(state.held[game, p]), state.held_soup[game, p], x0, y0, s)
    return img


def render_png(layout: Layout, state: GameState, game: int = 0, path: str | Path | None = None, scale: int = 64,
               caption: str | None = None, supersample: int = SUPERSAMPLE) -> Image.Image:
    """Draw one game as an RGB image of ``scale`` pixels per cell, with an optional caption band below.

    The image is (width * scale, height * scale) pixels, plus a caption band when a caption is
    given (see :func:`default_caption`); the caption is wrapped to fit the width
    (:func:`caption_layout`). Shapes are drawn ``supersample`` times larger and
    downsampled for antialiasing. Written atomically to ``path`` (PNG) if given.
    """
    _check_game(state, game)
    if scale < 8:
        raise ValueError(f"scale must be at least 8 pixels per cell, got {scale}.")
    if supersample < 1:
        raise ValueError(f"supersample must be at least 1, got {supersample}.")
    s = scale * supersample
    big = _draw_state(layout, state, game, s)
    img = big.resize((layout.width * scale, layout.height * scale), Image.Resampling.LANCZOS)
    if caption is not None:
        layout_ = caption_layout([caption], img.width, scale)
        img = _add_caption(img, layout_.lines[0], layout_)
    if path is not None:
        _save(path, lambda p: img.save(p, format="PNG", optimize=True))
    return img


@dataclass(frozen=True)
class CaptionLayout:
    """How captions fit under a ``width``-pixel frame: font size, margins and the wrapped lines."""

    font_size: int
    margin: int
    line_height: int
    band: int  # rows added below the kitchen
    lines: tuple[tuple[str, ...], ...]  # per caption, its lines


def _wrap(text: str, font, room: int, break_words: bool = False) -> list[str] | None:
    """Greedy lines of ``text`` no wider than ``room`` pixels, breaking between fields (runs of 2+
    spaces, e.g. ``'trial  step 3  score 20'``), then between words; a word wider than ``room``
    gives None, or with ``break_words`` is broken between characters."""
    def fits(t: str) -> bool:
        return font.getlength(t) <= room

    pieces: list[str] = []
    for field_ in (f for f in re.split(r" {2,}", text.strip()) if f):
        pieces.extend([field_] if fits(field_) else field_.split(" "))
    if not all(fits(p) for p in pieces):
        if not break_words:
            return None
        chunks: list[str] = []
        for piece in pieces:
            if fits(piece):
                chunks.append(piece)
                continue
            chunks.append("")
            for ch in piece:
                if chunks[-1] and not fits(chunks[-1] + ch):
                    chunks.append("")
                chunks[-1] += ch
        pieces = chunks
    lines: list[str] = []
    for piece in pieces:
        if lines and fits(f"{lines[-1]}  {piece}"):
            lines[-1] = f"{lines[-1]}  {piece}"
        else:
            lines.append(piece)
    return lines or [""]


def caption_layout(captions: Sequence[str], width: int, scale: int) -> CaptionLayout:
    """Fit every caption into ``width`` pixels: wrap at field and word breaks and, only when one word
    is wider than the frame, shrink the font (to 7 px, then break inside words). All captions share
    one layout, so that the frames of a GIF keep one size."""
    margin = max(3, round(scale * 0.12))
    room = max(1, width - 2 * margin)
    size = max(10, round(scale * 0.26))
    while True:
        font = _font(size)
        wrapped = [_wrap(c, font, room) for c in captions]
        if all(w is not None for w in wrapped) or size <= 7:
            break
        size -= 1
    # a word wider than the frame even at 7 px is broken between characters
    lines = [tuple(w if w is not None else _wrap(c, font, room, break_words=True))
             for c, w in zip(captions, wrapped, strict=True)]
    ascent, descent = font.getmetrics()
    line_height = ascent + descent + max(1, size // 5)
    n = max(len(w) for w in lines)
    band = max(14, n * line_height + 2 * max(2, margin // 2))
    return CaptionLayout(size, margin, line_height, band, tuple(lines))


def _add_caption(img: Image.Image, lines: Sequence[str], layout: CaptionLayout) -> Image.Image:
    out = Image.new("RGB", (img.width, img.height + layout.band), PALETTE["caption_bg"])
    out.paste(img, (0, 0))
    d = ImageDraw.Draw(out)
    d.line((0, img.height, img.width, img.height), fill=PALETTE["caption_line"], width=1)
    font = _font(layout.font_size)
    top = img.height + (layout.band - len(lines) * layout.line_height) / 2
    for i, line in enumerate(lines):
        d.text((layout.margin, top + (i + 0.5) * layout.line_height), line, fill=PALETTE["caption_text"],
               font=font, anchor="lm")
    return out


# --------------------------------------------------------------------------------------------------
# Trials: states over time and GIFs
# --------------------------------------------------------------------------------------------------


def rollout(layout: Layout, start: GameState, actions, rules: str = "2019", game: int = 0
            ) -> tuple[GameState, np.ndarray]:
    """Replay joint ``actions`` (T, 2) from game ``game`` of ``start``.

    Returns the T + 1 states as one batch (frame k is the state after k steps) and the cumulative
    score before each frame, shape (T + 1,).
    """
    from mesh.env.engine import Engine

    acts = np.asarray(actions, dtype=np.int64).reshape(-1, 2)
    eng = Engine(layout, rules=rules)
    cur = start.select(game)
    frames = [cur.copy()]
    scores = np.zeros(len(acts) + 1, dtype=np.float64)
    for k, a in enumerate(acts):
        res = eng.step(cur, a[None, :])
        scores[k + 1] = scores[k] + float(res.reward[0])
        frames.append(cur.copy())
    return GameState.concat(frames), scores


def _frame_list(states: Sequence[GameState] | GameState, game: int) -> list[tuple[GameState, int]]:
    if isinstance(states, GameState):
        return [(states, i) for i in range(states.n)]
    return [(s, game) for s in states]


def render_gif(layout: Layout, states: Sequence[GameState] | GameState, path: str | Path, fps: float = 8.0,
               scale: int = 40, stride: int = 1, captions: Sequence[str] | bool | None = True,
               scores: Sequence[float] | None = None, game: int = 0, hold_last: float = 1.0,
               colours: int = 128) -> Path:
    """Write an animated GIF of a sequence of states, atomically; returns the path.

    ``states`` is a list of GameState (game ``game`` of each is drawn) or one batch whose games are the
    frames. Every ``stride``-th frame is kept (the last frame always). ``captions``: True for
    :func:`default_caption` (with ``scores`` if given), a list of strings (one per input frame), one
    string for all, or None/False for none. The frames share one palette of ``colours`` colours; the last is shown
    ``hold_last`` extra seconds. Identical consecutive frames are merged by the GIF writer.
    """
    frames = _frame_list(states, game)
    if not frames:
        raise ValueError("render_gif needs at least one state.")
    if stride < 1:
        raise ValueError(f"stride must be at least 1, got {stride}.")
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}.")
    n = len(frames)
    if scores is not None and len(scores) != n:
        raise ValueError(f"got {len(scores)} scores for {n} frames.")
    if isinstance(captions, Sequence) and not isinstance(captions, str) and len(captions) != n:
        raise ValueError(f"got {len(captions)} captions for {n} frames.")
    keep = list(range(0, n, stride))
    if keep[-1] != n - 1:
        keep.append(n - 1)
    images, caps = [], []
    for k in keep:
        st, g = frames[k]
        if captions is True:
            caps.append(default_caption(st, g, None if scores is None else float(scores[k])))
        elif isinstance(captions, str):
            caps.append(captions)
        elif captions:
            caps.append(str(captions[k]))
        images.append(render_png(layout, st, g, scale=scale, supersample=2))
    if caps:  # one caption layout for every frame: the frames keep one size
        fit = caption_layout(caps, images[0].width, scale)
        images = [_add_caption(im, lines, fit) for im, lines in zip(images, fit.lines, strict=True)]
    palette = _shared_palette(images, colours)
    quantised = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    frame_ms = max(20, round(1000.0 * stride / fps))
    durations = [frame_ms] * len(quantised)
    durations[-1] += round(1000 * hold_last)

    def write(tmp: Path) -> None:
        quantised[0].save(tmp, format="GIF", save_all=True, append_images=quantised[1:], duration=durations,
                          loop=0, optimize=True, disposal=1)

    return _save(path, write)


def _shared_palette(images: list[Image.Image], colours: int) -> Image.Image:
    """One palette for all frames: every colour the drawing uses, then adaptive colours for the edges.

    The adaptive part is a median-cut palette of a mosaic of up to 12 frames spread over the sequence.
    """
    base: list[tuple[int, int, int]] = []
    for c in [*PALETTE.values(), *PLAYER_COLOURS, *PLAYER_DARK, (255, 255, 255),
              *(_soup_colour(a, 3 - a) for a in range(4))]:
        if c not in base:
            base.append(c)
    colours = max(len(base) + 8, min(256, colours))
    picks = sorted({round(i) for i in np.linspace(0, len(images) - 1, min(12, len(images)))})
    w, h = images[0].size
    mosaic = Image.new("RGB", (w, h * len(picks)))
    for j, i in enumerate(picks):
        mosaic.paste(images[i], (0, j * h))
    adaptive = mosaic.quantize(colors=colours - len(base), method=Image.Quantize.MEDIANCUT)
    extra = adaptive.getpalette()[: 3 * (colours - len(base))]
    flat = [v for c in base for v in c] + extra
    pal = Image.new("P", (1, 1))
    pal.putpalette(flat + [0] * (768 - len(flat)))
    return pal


# --------------------------------------------------------------------------------------------------
# Sprites: the PNG renderer's art cut into tiles, for the study's browser kitchen
# --------------------------------------------------------------------------------------------------

SPRITE_COLUMNS = 16
POT_LEVELS = 20  # cooking progress is drawn in this many steps (level -1: idle, POT_LEVELS: ready)
_SOUP_NUMS = [(on, tom) for n in (1, 2, 3) for on in range(n, -1, -1) for tom in [n - on]]
_OBJECT_SPRITES = {"onion": (ONION, None), "tomato": (TOMATO, None), "dish": (DISH, None),
                   **{f"soup_{on}{tom}": (SOUP, (on, tom, 0)) for on, tom in _SOUP_NUMS}}


class _SpriteLayout:
    """What :func:`_pot_contents` reads of a layout: a cook time of POT_LEVELS ticks for every recipe."""

    cook_time = np.full((4, 4), POT_LEVELS, dtype=np.int64)


def _sprite_drawers() -> dict:
    """Sprite name -> a function drawing it on a transparent tile of size ``s`` (the PNG renderer's code)."""
    out: dict = {}

    def tile(kind):
        def draw(d, s):
            if kind == FLOOR:
                d.rectangle((0, 0, s - 1, s - 1), fill=PALETTE["floor"], outline=PALETTE["floor_line"],
                            width=max(1, round(s * 0.012)))
                return
            _counter(d, 0, 0, s)
            {ONION_DISP: lambda: _crate(d, 0, 0, s, "onion"), TOMATO_DISP: lambda: _crate(d, 0, 0, s, "tomato"),
             DISH_DISP: lambda: _dish_stack(d, 0, 0, s), SERVE: lambda: _serve(d, 0, 0, s),
             POT: lambda: _pot_body(d, 0, 0, s)}.get(kind, lambda: None)()
        return draw

    for name, kind in (("floor", FLOOR), ("counter", COUNTER), ("onion_crate", ONION_DISP),
                       ("tomato_crate", TOMATO_DISP), ("dish_stack", DISH_DISP), ("serve", SERVE), ("pot", POT)):
        out[name] = tile(kind)
    for name, (code, nums) in _OBJECT_SPRITES.items():
        out[name] = lambda d, s, code=code, nums=nums: _object(d, code, s / 2, s * 0.47, s * 0.24, nums)
        for ori, (dx, dy) in enumerate(DIRECTIONS):
            r = 0.32  # the chef's body radius in tiles, as in _chef
            out[f"held_{name}_{ori}"] = (lambda d, s, code=code, nums=nums, dx=dx, dy=dy, r=r:
                                         _object(d, code, s / 2 + dx * r * s * 1.05, s / 2 + dy * r * s * 1.05,
                                                 s * 0.2, nums))
    for p in range(2):
        for ori in range(4):
            out[f"chef{p}_{ori}"] = lambda d, s, p=p, ori=ori: _chef(d, p, ori, NOTHING, None, 0, 0, s)
    for on, tom in _SOUP_NUMS:
        for level in range(-1, POT_LEVELS + 1):
            out[f"pot_{on}{tom}_{level}"] = (lambda d, s, on=on, tom=tom, level=level:
                                             _pot_contents(d, _SpriteLayout, 0, 0, s, (on, tom, level)))
    return out


@lru_cache(maxsize=4)
def sprite_atlas(tile: int = 64, supersample: int = SUPERSAMPLE) -> tuple[Image.Image, dict]:
    """Every sprite of the kitchen as one RGBA atlas of ``tile``-pixel tiles, and its index.

    The sprites are drawn by the same functions as :func:`render_png` (terrain tiles, objects on a
    counter, each chef in each facing, held objects per facing, pot contents per recipe and cooking
    level), so a client that composes them draws the same kitchen. The index: ``{"tile", "columns",
    "pot_levels", "sprites": {name: [column, row]}, "palette": {...}, "players": [...]}``.
    """
    if tile < 8 or supersample < 1:
        raise ValueError("tile must be at least 8 pixels and supersample at least 1.")
    drawers = _sprite_drawers()
    s = tile * supersample
    rows = -(-len(drawers) // SPRITE_COLUMNS)
    atlas = Image.new("RGBA", (SPRITE_COLUMNS * tile, rows * tile), (0, 0, 0, 0))
    index: dict[str, list[int]] = {}
    for k, (name, draw) in enumerate(drawers.items()):
        big = Image.new("RGBA", (s, s), (0, 0, 0, 0))
        draw(ImageDraw.Draw(big), s)
        col, row = k % SPRITE_COLUMNS, k // SPRITE_COLUMNS
        atlas.paste(big.resize((tile, tile), Image.Resampling.LANCZOS), (col * tile, row * tile))
        index[name] = [col, row]
    def hexa(rgb) -> str:
        return "#" + "".join(f"{v:02x}" for v in rgb)

    meta = {"tile": tile, "columns": SPRITE_COLUMNS, "pot_levels": POT_LEVELS, "sprites": index,
            "palette": {k: hexa(v) for k, v in PALETTE.items()}, "players": [hexa(c) for c in PLAYER_COLOURS],
            "players_dark": [hexa(c) for c in PLAYER_DARK]}
    return atlas, meta


def sprite_atlas_png(tile: int = 64) -> bytes:
    """:func:`sprite_atlas` encoded as PNG bytes."""
    import io

    buf = io.BytesIO()
    sprite_atlas(tile)[0].save(buf, format="PNG", optimize=True)
    return buf.getvalue()
