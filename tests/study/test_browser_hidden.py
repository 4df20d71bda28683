"""A hidden-order kitchen of the testbed in a real headless Chromium: the study plays signal_split with
no [orders] table (the layout's hidden_orders give them), the participant takes the seer's seat
(chef 1) beside the adaptive scripted cook, the page draws the tomato dispenser's sprite and the
order card, and the export records every step's order and the seer."""

from __future__ import annotations

import io
import json
import zipfile

import httpx
import pandas as pd
from study_helpers import (
    ADMIN,
    CHROMIUM,
    CHROMIUM_ARGS,
    EXPORT_HANG_GUARD_S,
    browser_marks,
    play_round,
    ws_messages,
)

from mesh.env.layout import load_layout
from mesh.study.browser_flow import consent_to_game

pytestmark = browser_marks()
STUDY = {"step_ms": 100.0, "round_s": 3.0, "tutorial": False, "demographics": False, "device_check": False,
         "layouts": ["signal_split"], "agents": ["signal-cook:adaptive"], "labels": ["A"], "flush_s": 0.2}

# The share of a cell's pixels on the canvas equal (within 2 per channel) to the atlas sprite the
# page draws there, the sprite enlarged as the page enlarges it (whole multiples, nearest pixel).
SPRITE_MATCH = """async ([cx, cy, width, ch]) => {
    const c = document.querySelector('canvas'), ctx = c.getContext('2d');
    const meta = await (await fetch('/static/sprites.json')).json();
    const img = new Image(); img.src = '/static/sprites.png'; await img.decode();
    const cell = c.width / width, top = Math.round(cell * 0.9), t = meta.tile, pos = meta.frames[meta.terrain[ch]];
    const off = document.createElement('canvas'); off.width = off.height = cell;
    const oc = off.getContext('2d'); oc.imageSmoothingEnabled = false;
    oc.drawImage(img, pos[0], pos[1], t, t, 0, 0, cell, cell);
    const want = oc.getImageData(0, 0, cell, cell).data, got = ctx.getImageData(cx * cell, cy * cell + top, cell, cell).data;
    let same = 0;
    for (let i = 0; i < want.length; i += 4)
        if ([0, 1, 2].every((k) => Math.abs(want[i + k] - got[i + k]) <= 2)) same++;
    return same / (cell * cell);
}"""


def test_the_participant_is_the_seer_of_signal_split_beside_the_adaptive_cook(make_server):
    from playwright.sync_api import sync_playwright

    lay = load_layout("signal_split")
    tomato, onion = (next(lay.xy(c) for c in range(lay.n_cells) if lay.grid[c // lay.width][c % lay.width] == ch)
                     for ch in "TO")
    srv = make_server(**STUDY)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        page = browser.new_context(viewport={"width": 1100, "height": 900}).new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        got = ws_messages(page)
        consent_to_game(page, srv.base + "/?pid=hidden-seer")
        page.click("#start-round")
        page.wait_for_selector("#start-round", state="hidden", timeout=15000)
        sprites = {ch: page.evaluate(SPRITE_MATCH, [*xy, lay.width, ch]) for ch, xy in (("T", tomato), ("O", onion))}
        swapped = page.evaluate(SPRITE_MATCH, [*tomato, lay.width, "O"])  # the onion sprite is not what is there
        (card,) = play_round([page])
        browser.close()
    assert not errors, errors
    (hello,) = [json.loads(m) for m in got if json.loads(m)["type"] == "round"]
    assert hello["human_index"] == 1 and hello["agent_index"] == 0 and hello["sees_order"] is True
    assert hello["order_kinds"] == ["onion", "tomato"]
    frames = [json.loads(m) for m in got if json.loads(m)["type"] == "s"]
    assert len(frames) > 20 and all(f["order"] in ("onion", "tomato") for f in frames)
    assert card > 100  # the order card in the HUD
    assert sprites["T"] > 0.95 and sprites["O"] > 0.95 and swapped < 0.8, (sprites, swapped)

    r = httpx.get(srv.base + "/admin/export.zip", headers={"Authorization": f"Bearer {ADMIN}"},
                  timeout=EXPORT_HANG_GUARD_S)
    assert r.status_code == 200
    z = zipfile.ZipFile(io.BytesIO(r.content))
    steps = pd.read_csv(z.open("steps.csv"))
    rounds = pd.read_csv(z.open("rounds_raw.csv"))
    assert len(steps) == 30 and set(steps["order_kind"]) <= {"onion", "tomato"}
    (orders,) = [json.loads(o) for o in rounds["orders"]]
    assert orders["seer"] == 1 and orders["kinds"] == ["onion", "tomato"]
    assert list(rounds["agent"]) == ["signal-cook:adaptive"] and list(rounds["agent_index"]) == [0]
