"""Rendering game states: a plain-text grid, a PNG drawn with Pillow, and animated GIFs of trials.

The PNG and GIF kitchens are Overcooked-AI's own pixel art (:mod:`mesh.env.sprites`), drawn
deterministically: the same state gives the same text and the same pixels. Quick start::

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
import io
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from mesh.env import sprites
from mesh.env.engine import Engine
from mesh.env.layout import COUNTER, POT, TERRAIN_TO_CHAR, Layout
from mesh.env.orders import ORDER_SOUPS
from mesh.env.state import DISH, NOTHING, ONION, SOUP, TOMATO, GameState
from mesh.paths import atomic_write

__all__ = ["render_ascii", "render_png", "render_gif", "rollout", "default_caption", "caption_layout", "soup_status",
           "order_text"]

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

# 3 characters per cell, from the layout file's character: floor blank, counter XXX, [O] [T] [D] [S] (pots apart)
_TERRAIN_TOKENS = {kind: {" ": "   ", "X": "XXX"}.get(ch, f"[{ch}]") for kind, ch in TERRAIN_TO_CHAR.items()
                   if kind != POT}


def _ascii_legend(arrows: Sequence[str]) -> str:
    return (f"legend: XXX counter, XoX counter holding an object, [O] [T] [D] onion/tomato/dish dispenser, "
            f"[S] serving window, Pn~ pot with n items (' ' idle, ~ cooking, ! ready), "
            f"0{arrows[0]}o chef 0 facing {DIRECTION_NAMES[0]} holding o; "
            f"o onion, t tomato, d dish, s soup")


def render_ascii(layout: Layout, state: GameState, game: int = 0, unicode: bool = True,
                 order: str | None = None) -> str:
    """The kitchen of one game as text: 3 characters per cell, then pot/soup/chef details and a legend.

    Cells: ``XXX`` counter (``XoX`` with an onion on it), ``[O]``/``[T]``/``[D]`` dispensers, ``[S]``
    serving window, ``P3~`` a pot with 3 items cooking (``' '`` idle, ``!`` ready), ``1↑d`` chef 1
    facing north holding a dish; chefs are numbered 0 and 1, the engine's player index. ``unicode=False`` draws the facing as ``^ v > <``. ``order`` (an
    order kind of :mod:`mesh.env.orders`, for a viewer who may see it) adds the order card's line
    (:func:`order_text`) under the header.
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
                tok = f"{p}{arrows[int(state.ori[game, p])]}{OBJECT_CHARS[int(state.held[game, p])]}"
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
    lines = [f"{layout.name}  t={int(state.t[game])}", *([order_text(order)] if order else []), *rows]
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
        lines.append(f"chef {p} ({x},{y}) facing {DIRECTION_NAMES[int(state.ori[game, p])]}, holding {what}")
    lines.append(_ascii_legend(arrows))
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------
# PNG
# --------------------------------------------------------------------------------------------------

PALETTE = {
    "timer": (255, 0, 0), "timer_edge": (255, 255, 255),  # the cooking tick, red as in Overcooked-AI
    "caption_bg": (255, 255, 255), "caption_text": (40, 40, 40), "caption_line": (210, 205, 196),
    "card_band": (59, 42, 26), "card_bg": (255, 248, 225), "card_text": (59, 42, 26),  # the order card
}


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


def _timer_text(layout: Layout, nums) -> str:
    """The cooking tick written over a pot (Overcooked-AI's timer): ``''`` while the soup waits."""
    n_on, n_tom, tick = (int(v) for v in nums)
    return "" if tick < 0 or n_on + n_tom == 0 else str(min(tick, int(layout.cook_time[n_on, n_tom])))


def _draw_timers(img: Image.Image, layout: Layout, state: GameState, game: int, scale: int) -> None:
    d = ImageDraw.Draw(img)
    font = _font(max(7, round(scale * 0.3)))
    for c in layout.pot_cells:
        if int(state.obj[game, c]) != SOUP:
            continue
        text = _timer_text(layout, state.soup[game, c])
        if text:
            x, y = layout.xy(int(c))
            d.text(((x + 0.5) * scale, (y + 0.86) * scale), text, fill=PALETTE["timer"], font=font, anchor="ms",
                   stroke_width=max(1, scale // 32), stroke_fill=PALETTE["timer_edge"])


def default_caption(state: GameState, game: int = 0, score: float | None = None) -> str:
    """``'t = 12'``, or ``'t = 12   score = 40'`` when a score is given."""
    text = f"t = {int(state.t[game])}"
    if score is not None:
        text += f"   score = {score:g}"
    return text


def render_png(layout: Layout, state: GameState, game: int = 0, path: str | Path | None = None, scale: int = 60,
               caption: str | None = None, order: str | None = None) -> Image.Image:
    """Draw one game as an RGB image of ``scale`` pixels per cell, with an optional caption band below.

    The kitchen is Overcooked-AI's pixel art (:mod:`mesh.env.sprites`), enlarged without smoothing
    (exactly when ``scale`` is a multiple of 15), with each cooking pot's tick written over it. The
    image is (width * scale, height * scale) pixels, plus a caption band when a caption is given
    (see :func:`default_caption`), wrapped to fit the width (:func:`caption_layout`). Written
    atomically to ``path`` (PNG) if given.
    """
    _check_game(state, game)
    if scale < 8:
        raise ValueError(f"scale must be at least 8 pixels per cell, got {scale}.")
    small = sprites.compose(layout, state, game)
    img = small.convert("RGB").resize((layout.width * scale, layout.height * scale), Image.Resampling.NEAREST)
    _draw_timers(img, layout, state, game, scale)
    if order is not None:
        img = _add_order_card(img, order, scale)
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
               scale: int = 45, stride: int = 1, captions: Sequence[str] | bool | None = True,
               scores: Sequence[float] | None = None, game: int = 0, hold_last: float = 1.0,
               colours: int = 128, orders: Sequence[str | None] | None = None,
               decorate: Callable[[Image.Image, int], Image.Image] | None = None) -> Path:
    """Write an animated GIF of a sequence of states, atomically; returns the path.

    ``states`` is a list of GameState (game ``game`` of each is drawn) or one batch whose games are the
    frames. Every ``stride``-th frame is kept (the last frame always). ``captions``: True for
    :func:`default_caption` (with ``scores`` if given), a list of strings (one per input frame), one
    string for all, or None/False for none. The frames share one palette of ``colours`` colours; the last is shown
    ``hold_last`` extra seconds. Identical consecutive frames are merged by the GIF writer.
    ``orders`` (one order kind or None per input frame, for a viewer who may see them) adds the
    order card's band to every frame (empty where None), as :func:`render_png` draws it.
    ``decorate(image, k)``, if given, redraws the kitchen of input frame ``k`` before the order card and
    the caption are added (e.g. a marker on a chef and a panel beside the kitchen; every frame the same size).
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
    if orders is not None and len(orders) != n:
        raise ValueError(f"got {len(orders)} orders for {n} frames.")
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
        image = render_png(layout, st, g, scale=scale)
        image = image if decorate is None else decorate(image, k)
        images.append(image if orders is None else _add_order_card(image, orders[k], scale))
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
    """One palette for all frames: every colour of the sprites and the captions, then adaptive colours
    (a median-cut palette of a mosaic of up to 12 frames spread over the sequence) for the text's edges."""
    base: list[tuple[int, int, int]] = []
    for c in [*sprites.palette(), *PALETTE.values()]:
        if c not in base:
            base.append(c)
    base = base[:max(0, min(256, colours) - 8)]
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
# The study's browser kitchen: the same frames in one sheet
# --------------------------------------------------------------------------------------------------


def sprite_atlas_png() -> bytes:
    """:func:`mesh.env.sprites.atlas`'s sheet encoded as PNG bytes (the study page's ``sprites.png``)."""
    buf = io.BytesIO()
    sprites.atlas()[0].save(buf, format="PNG", optimize=True)
    return buf.getvalue()


# --------------------------------------------------------------------------------------------------
# The order card (mesh.env.orders): the current order, drawn only for a viewer who may see it
# --------------------------------------------------------------------------------------------------


def order_text(order: str) -> str:
    """The order card as text (the ASCII frame's line): ``'order: tomato soup (3 tomatoes)'``."""
    if order not in ORDER_SOUPS:
        raise ValueError(f"unknown order {order!r}; orders are {', '.join(ORDER_SOUPS)}.")
    return f"order: {order} soup (3 {'tomatoes' if order == 'tomato' else 'onions'})"


def _add_order_card(img: Image.Image, order: str | None, scale: int) -> Image.Image:
    """``img`` with a band above it holding the order card: the word ORDER, the ordered soup's sprite
    and the soup's name (an empty band where ``order`` is None, so that a GIF's frames keep one size)."""
    band = max(14, round(scale * 0.9))
    out = Image.new("RGB", (img.width, img.height + band), PALETTE["card_band"])
    out.paste(img, (0, band))
    if order is None:
        return out
    order_text(order)  # refuses an unknown order
    d = ImageDraw.Draw(out)
    pad = max(2, band // 8)
    font = _font(max(7, round(band * 0.34)))
    head, name, icon = "ORDER", f"{order} soup", band - 2 * pad
    w_head, w_name = round(font.getlength(head)), round(font.getlength(name))
    width = min(img.width - 2 * pad, w_head + icon + w_name + 4 * pad)
    d.rounded_rectangle((pad, pad, pad + width, band - pad), radius=pad, fill=PALETTE["card_bg"])
    d.text((2 * pad, band / 2), head, fill=PALETTE["card_text"], font=font, anchor="lm")
    soup = sprites.frames()[sprites.soup_frame("done", *ORDER_SOUPS[order])].resize((icon, icon),
                                                                                 Image.Resampling.NEAREST)
    out.paste(soup, (2 * pad + w_head + pad // 2, pad), soup)
    d.text((3 * pad + w_head + icon, band / 2), name, fill=PALETTE["card_text"], font=font, anchor="lm")
    return out
