"""Regenerate the example figures of docs/rendering.md: ``python docs/figures/render/make_figures.py``.

The GIF follows two scripted chefs (a tiny greedy controller written for this demo, not an agent of
the toolkit) who cook and serve onion soups in cramped_room.
"""

from __future__ import annotations

import os
from collections import deque
from pathlib import Path

import numpy as np
from PIL import Image

from mesh.env import Engine, load_layout, state_from_dict
from mesh.env.layout import DISH_DISP, ONION_DISP, SERVE
from mesh.env.render import render_ascii, render_gif, render_png, rollout, soup_status
from mesh.env.state import DISH, INTERACT, ONION, SOUP, STAY, GameState
from mesh.paths import atomic_write, atomic_write_text

HERE = Path(__file__).parent


def hand_made():
    """asymmetric_advantages with a chef carrying soup, one carrying a dish, a cooking and a ready pot."""
    layout = load_layout("asymmetric_advantages")
    d = {"players": [
        {"position": [2, 2], "orientation": [1, 0],
         "held_object": {"name": "soup", "position": [2, 2], "_ingredients": ["onion"] * 3, "cooking_tick": 20}},
        {"position": [6, 3], "orientation": [-1, 0], "held_object": {"name": "dish", "position": [6, 3]}}],
        "objects": [
            {"name": "soup", "position": [4, 2], "_ingredients": ["onion"] * 3, "cooking_tick": 8},
            {"name": "soup", "position": [4, 3], "_ingredients": ["onion"] * 3, "cooking_tick": 25},
            {"name": "onion", "position": [3, 0]},
            {"name": "dish", "position": [8, 3]},
            {"name": "onion", "position": [0, 2]}],
        "timestep": 37}
    return layout, state_from_dict(d, layout)


def _step_towards(layout, state: GameState, p: int, targets: list[int]) -> int:
    """The action that brings chef ``p`` one step closer to interacting with the nearest of ``targets``."""
    pos, other = int(state.pos[0, p]), int(state.pos[0, 1 - p])
    for t in targets:  # already next to a target: face it, then interact
        for d in range(4):
            if layout.facing[pos * 4 + d] == t:
                return INTERACT if int(state.ori[0, p]) == d else d
    goals = {int(layout.facing[t * 4 + d]) for t in targets for d in range(4)} - {-1}
    prev = {pos: None}
    queue = deque([pos])
    while queue:
        c = queue.popleft()
        if c in goals:
            while prev[c] is not None and prev[c][0] != pos:
                c = prev[c][0]
            return STAY if prev[c] is None else prev[c][1]
        for d in range(4):
            n = int(layout.move_to[c * 4 + d])
            if n != c and n != other and n not in prev:
                prev[n] = (c, d)
                queue.append(n)
    return STAY


def scripted_actions(layout, start: GameState, steps: int) -> np.ndarray:
    """Chef 1 fills the pot with onions; chef 2 fetches a dish, plates the soup and serves it."""
    eng = Engine(layout)
    s = start.copy()
    terrain = layout.terrain
    pot = int(layout.pot_cells[0])
    onions = [int(c) for c in np.flatnonzero(terrain == ONION_DISP)]
    dishes = [int(c) for c in np.flatnonzero(terrain == DISH_DISP)]
    serve = [int(c) for c in np.flatnonzero(terrain == SERVE)]
    acts = []
    for _ in range(steps):
        status = soup_status(layout, s.soup[0, pot]) if s.obj[0, pot] == SOUP else "empty"
        full = s.obj[0, pot] == SOUP and s.soup[0, pot, :2].sum() == 3
        joint = []
        for p in range(2):
            h = int(s.held[0, p])
            if h == SOUP:
                a = _step_towards(layout, s, p, serve)
            elif h == DISH:
                a = _step_towards(layout, s, p, [pot]) if status == "ready" else STAY
            elif h == ONION and full:  # put it down on a free counter
                free = [int(c) for c in layout.counter_cells if s.obj[0, c] == 0]
                a = _step_towards(layout, s, p, free)
            elif h == ONION:
                a = _step_towards(layout, s, p, [pot])
            elif p == 0:  # when the pot is full, wait by the onions (out of the way) without taking one
                a = _step_towards(layout, s, p, onions)
                a = STAY if full and a == INTERACT else a
            else:
                busy = s.obj[0, pot] == SOUP and s.soup[0, pot, :2].sum() >= 2
                a = _step_towards(layout, s, p, dishes if busy else onions)
            joint.append(a)
        # both walking into one cell (or swapping) blocks both: chef 2 gives way
        nxt = [int(layout.move_to[int(s.pos[0, p]) * 4 + a]) if a < STAY else int(s.pos[0, p])
               for p, a in enumerate(joint)]
        if nxt[0] == nxt[1] or (nxt[0] == s.pos[0, 1] and nxt[1] == s.pos[0, 0]):
            joint[1] = STAY
        acts.append(joint)
        eng.step(s, np.array([joint]))
    return np.array(acts)


def main() -> None:
    layout, state = hand_made()
    render_png(layout, state, path=HERE / "hand_made.png", scale=60, caption="t = 37   score = 40")
    atomic_write_text(HERE / "hand_made.txt", render_ascii(layout, state) + "\n")  # the text frame of docs/rendering.md

    # one tile per study layout, each after 200 random joint actions
    rng = np.random.default_rng(0)
    tiles = []
    for name in ("cramped_room", "asymmetric_advantages", "coordination_ring", "forced_coordination",
                 "counter_circuit"):
        lay = load_layout(name)
        acts = rng.choice(6, size=(200, 2), p=[0.15, 0.15, 0.15, 0.15, 0.05, 0.35])
        frames, scores = rollout(lay, Engine(lay).reset(), acts)
        tiles.append(render_png(lay, frames.select(200), scale=45, caption=f"{name}   t = 200"))
    gap = 12
    width = sum(t.width for t in tiles[:3]) + 2 * gap
    height = max(t.height for t in tiles[:3]) + gap + max(t.height for t in tiles[3:])
    sheet = Image.new("RGB", (width, height), (255, 255, 255))
    x = 0
    for t in tiles[:3]:
        sheet.paste(t, (x, 0))
        x += t.width + gap
    x, y = 0, max(t.height for t in tiles[:3]) + gap
    for t in tiles[3:]:
        sheet.paste(t, (x, y))
        x += t.width + gap
    atomic_write(HERE / "layouts.png", lambda p: sheet.save(p, format="PNG", optimize=True))
    os.chmod(HERE / "layouts.png", 0o644)

    lay = load_layout("cramped_room")
    start = Engine(lay).reset()
    acts = scripted_actions(lay, start, 100)
    frames, scores = rollout(lay, start, acts)
    render_gif(lay, frames, HERE / "cramped_room.gif", fps=8, scale=45, scores=scores)
    print(f"score {scores[-1]:g} after {len(acts)} steps")


if __name__ == "__main__":
    main()
