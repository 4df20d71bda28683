"""Pictures of watched games (:mod:`mesh.rollouts.watch`): the kitchen with the robot chef marked and
the agent's belief as a bar panel beside it, as PNG frames and GIFs, and the belief over time per partner.

The kitchen is :func:`mesh.env.render.render_png`'s; :func:`frame` rings the agent's chef (labelled
"robot") and adds the panel: the belief over the partner's strategies (the likeliest bar highlighted),
the policy the agent acts with, the soups so far and who the partner is. :func:`write_gif` animates a
game with :func:`mesh.env.render.render_gif` (the belief over time: :mod:`mesh.rollouts.belief_figure`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from mesh.env.layout import load_layout
from mesh.env.render import render_gif, render_png
from mesh.paths import atomic_write
from mesh.rollouts.watch import STEP_S, Watched

ROBOT = (214, 39, 40)  # the robot's ring and tag (neither hat's colour)
BAR = (90, 140, 200)
BAR_TOP = (214, 39, 40)
PANEL_BG = (250, 248, 243)
INK = (40, 40, 40)
FAINT = (225, 221, 212)


def _font(size: int) -> ImageFont.ImageFont:
    return ImageFont.load_default(size=size)


def mark_robot(img: Image.Image, cell_xy: tuple[int, int], scale: int) -> Image.Image:
    """A ring round the robot's cell and a ``robot`` tag on its top edge, drawn on ``img`` (returned)."""
    d = ImageDraw.Draw(img)
    x, y = cell_xy[0] * scale, cell_xy[1] * scale
    width = max(2, scale // 14)
    d.rounded_rectangle((x + 1, y + 1, x + scale - 2, y + scale - 2), radius=scale // 5, outline=ROBOT, width=width)
    font = _font(max(8, scale // 4))
    tw = font.getlength("robot")
    th = max(8, scale // 4) + 2
    d.rectangle((x + (scale - tw) / 2 - 2, y, x + (scale + tw) / 2 + 2, y + th), fill=ROBOT)
    d.text((x + scale / 2, y + th / 2), "robot", fill=(255, 255, 255), font=font, anchor="mm")
    return img


def _panel_lines(labels: Sequence[str], agent: str, partner: str, policies: Sequence[str] | None,
                 order: bool) -> list[str]:
    """The widest texts the panel may hold for one game (its width is set by them, so a GIF keeps one size)."""
    lines = [f"{agent}'s belief", "(keeps none)", "soups 99", f"partner {partner}"]
    lines += [f"{name}  100 %" for name in labels]
    lines += [f"plays {p}" for p in policies or []]
    return lines + (["order tomato (seen by partner)"] if order else [])


def panel_width(scale: int, font_size: int, lines: Sequence[str]) -> int:
    """The panel's width: four kitchen cells, or wider where its texts need it."""
    pad = max(4, scale // 8)
    widest = max(_font(font_size + 1).getlength(line) for line in lines)
    return max(4 * scale, int(widest) + 2 * pad + 2)


def _font_size(height: int) -> int:
    return max(9, min(15, height // 13))


def belief_panel(height: int, scale: int, belief: np.ndarray | None, labels: Sequence[str], agent: str,
                 partner: str, soups: int, policy: str | None = None, order: str | None = None,
                 width: int | None = None) -> Image.Image:
    """The panel beside the kitchen: ``agent``'s belief over its partner's strategies as bars (or a note
    that the agent keeps none), the policy it acts with, the soups so far, the hidden order (a kitchen
    with hidden orders: what the partner sees and the agent does not) and the partner."""
    size = _font_size(height)
    width = width or panel_width(scale, size, _panel_lines(labels, agent, partner, [policy] if policy else None,
                                                            order is not None))
    img = Image.new("RGB", (width, height), PANEL_BG)
    d = ImageDraw.Draw(img)
    pad = max(4, scale // 8)
    font, bold = _font(size), _font(size + 1)
    line = size + max(3, size // 3)
    y = pad
    d.text((pad, y), f"{agent}'s belief", fill=INK, font=bold)
    y += line + 2
    if belief is None:
        d.text((pad, y), "(keeps none)", fill=INK, font=font)
        y += line
    else:
        top = int(np.argmax(belief))
        room = width - 2 * pad
        for j, p in enumerate(belief):
            d.text((pad, y), f"{labels[j]}  {100 * float(p):.0f} %", fill=INK, font=font)
            y += line
            bar = max(1, round(room * float(p)))
            d.rectangle((pad, y, pad + room, y + size - 2), fill=FAINT)
            d.rectangle((pad, y, pad + bar, y + size - 2), fill=BAR_TOP if j == top else BAR)
            y += size + 2
    if policy is not None:
        d.text((pad, y), f"plays {policy}", fill=INK, font=font)
        y += line
    d.text((pad, y), f"soups {soups}", fill=INK, font=bold)
    y += line
    if order is not None:
        d.text((pad, y), f"order {order} (seen by partner)", fill=INK, font=font)
        y += line
    d.text((pad, y), f"partner {partner}", fill=INK, font=font)
    return img


def frame(w: Watched, game: int, t: int, scale: int = 45, kitchen: Image.Image | None = None) -> Image.Image:
    """Game ``game`` after ``t`` steps: the kitchen (``kitchen``, else drawn), the robot ringed, and the panel."""
    lay = load_layout(w.layout)
    state = w.states[t]
    img = kitchen if kitchen is not None else render_png(lay, state, game, scale=scale)
    mark_robot(img, lay.xy(int(state.pos[game, w.agent_index])), scale)
    beliefs = w.beliefs
    belief = None if beliefs is None else beliefs[t, game]
    chosen = w.chosen
    policy = None if chosen is None or w.policy_names is None else w.policy_names[int(chosen[max(0, t - 1), game])]
    names, partner = w.strategy_names(), w.partner_title(game)
    width = panel_width(scale, _font_size(img.height), _panel_lines(names, w.agent_name, partner, w.policy_names,
                                                                    w.order_kinds is not None))
    panel = belief_panel(img.height, scale, belief, names, w.agent_name, partner, int(w.soups[t][game]), policy,
                         order=w.order(game, t), width=width)
    out = Image.new("RGB", (img.width + panel.width, img.height), PANEL_BG)
    out.paste(img, (0, 0))
    out.paste(panel, (img.width, 0))
    return out


def caption(w: Watched, game: int, t: int) -> str:
    """The line under a frame: who plays whom, the time and the soups."""
    return (f"{w.agent_name} (chef {w.agent_index}) with {w.members[game]}   "
            f"t = {t * STEP_S:.1f} s   soups {int(w.soups[t][game])}")


def write_frame(w: Watched, game: int, t: int, path: str | Path, scale: int = 45) -> Path:
    """:func:`frame` with its caption, saved as PNG (atomically)."""
    lay = load_layout(w.layout)
    img = render_png(lay, w.states[t], game, scale=scale, caption=caption(w, game, t))
    kitchen = img.crop((0, 0, lay.width * scale, lay.height * scale))
    top = frame(w, game, t, scale, kitchen=kitchen)
    out = Image.new("RGB", (top.width, img.height), (255, 255, 255))
    out.paste(img.crop((0, kitchen.height, img.width, img.height)), (0, kitchen.height))
    out.paste(top, (0, 0))
    path = Path(path)
    atomic_write(path, lambda tmp: out.save(tmp, format="PNG", optimize=True))
    return path


def write_gif(w: Watched, game: int, path: str | Path, scale: int = 30, stride: int = 2,
              fps: float = 1 / STEP_S) -> Path:
    """An animated GIF of game ``game`` (every ``stride``-th step, at the study's pace by default)."""
    lay = load_layout(w.layout)
    caps = [caption(w, game, t) for t in range(len(w.states))]
    return render_gif(lay, w.states, path, fps=fps, scale=scale, stride=stride, captions=caps, game=game,
                      decorate=lambda img, t: frame(w, game, t, scale, kitchen=img))


__all__ = ["frame", "belief_panel", "panel_width", "mark_robot", "caption", "write_frame", "write_gif"]
