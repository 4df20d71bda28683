"""Orders in real headless Chromium browsers, on orders_room (onion and tomato dispensers): the seer's
page draws the order card, the other player's WebSocket messages never carry the order, and the
export records the order of every step."""

from __future__ import annotations

import io
import json
import time
import zipfile

import httpx
import pandas as pd
from study_helpers import ADMIN, CHROMIUM, CHROMIUM_ARGS, EXPORT_HANG_GUARD_S, browser_marks

from mesh.study.browser_flow import consent_to_game

pytestmark = browser_marks()
BASE = {"step_ms": 100.0, "round_s": 3.0, "tutorial": False, "demographics": False, "device_check": False,
        "layouts": ["orders_room"], "flush_s": 0.2}
PAIRS = {**BASE, "mode": "human-human", "pair_layouts": ["orders_room"], "pair_countdown_s": 1.0,
         "orders": {"orders_room": {"seer": 0, "kinds": ["onion", "tomato"]}}}
CARD = [255, 248, 225]  # the card's cream (game.js drawOrder)


def _messages(page) -> list[str]:
    """The text of every WebSocket message the page receives."""
    got: list[str] = []
    page.on("websocket", lambda ws: ws.on("framereceived", got.append))
    return got


def _card_pixels(page) -> int:
    """How many pixels of the canvas's HUD band have the card's colour."""
    return page.evaluate("""(card) => {
        const c = document.querySelector('canvas'), ctx = c.getContext('2d');
        const h = Math.round(c.height * 0.2), d = ctx.getImageData(0, 0, c.width, h).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4) if (d[i] === card[0] && d[i + 1] === card[1] && d[i + 2] === card[2]) n++;
        return n;
    }""", CARD)


def _play(pages, seconds: float = 30.0) -> list[int]:
    """Press keys until the round is over on every page; the card pixels seen on each page (max)."""
    deadline, presses, card = time.monotonic() + seconds, 0, [0] * len(pages)
    while not all(p.locator("#round-done").is_visible() for p in pages):
        assert time.monotonic() < deadline, "the round did not end"
        for k, p in enumerate(pages):
            if not p.locator("#round-done").is_visible():
                card[k] = max(card[k], _card_pixels(p))
                p.keyboard.press(["ArrowLeft", "ArrowUp", " ", "ArrowRight"][(presses + k) % 4])
        presses += 1
        pages[0].wait_for_timeout(60)
    return card


def test_only_the_seer_sees_the_order_in_a_pair_round(make_server):
    from playwright.sync_api import sync_playwright

    srv = make_server(**PAIRS)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        pages, seen, errors = [], [], []
        for name in ("oa", "ob"):
            page = browser.new_context(viewport={"width": 1100, "height": 900}).new_page()
            page.on("pageerror", lambda e: errors.append(str(e)))
            seen.append(_messages(page))
            consent_to_game(page, srv.base + f"/?pid=orders-{name}")
            page.click("#start-round")
            pages.append(page)
        for p in pages:
            p.wait_for_selector("#lobby", state="hidden", timeout=15000)
            p.wait_for_selector("#start-round", state="hidden", timeout=15000)
        orders_drawn = [p.evaluate("() => document.querySelector('canvas').dataset.order") for p in pages]
        card = _play(pages)
        browser.close()
    assert not errors, errors
    rounds = [json.loads(m) for s in seen for m in s if json.loads(m)["type"] == "round"]
    seer = next(k for k, s in enumerate(seen) if any(json.loads(m).get("human_index") == 0 for m in s
                                                      if json.loads(m)["type"] == "round"))
    other = 1 - seer
    assert [r.get("sees_order", False) for r in sorted(rounds, key=lambda r: r["human_index"])] == [True, False]
    frames = [[json.loads(m) for m in s if json.loads(m)["type"] == "s"] for s in seen]
    assert len(frames[seer]) > 20 and all(f["order"] in ("onion", "tomato") for f in frames[seer])
    assert frames[other] and not any('"order"' in m or "tomato" in m for m in seen[other])
    assert orders_drawn[seer] in ("onion", "tomato") and orders_drawn[other] == ""
    assert card[seer] > 100 and card[other] == 0

    r = httpx.get(srv.base + "/admin/export.zip", headers={"Authorization": f"Bearer {ADMIN}"},
                  timeout=EXPORT_HANG_GUARD_S)
    assert r.status_code == 200
    z = zipfile.ZipFile(io.BytesIO(r.content))
    steps = pd.read_csv(z.open("steps.csv"))
    rounds_raw = pd.read_csv(z.open("rounds_raw.csv"))
    assert len(steps) == 30 and set(steps["order_kind"]) <= {"onion", "tomato"}
    assert steps.sort_values("t")["order_kind"].iloc[0] == frames[seer][0]["order"]  # the first frame's order
    recorded = [json.loads(o) for o in rounds_raw["orders"]]
    assert len(recorded) == 2 and all(o["seer"] == 0 and o["kinds"] == ["onion", "tomato"] for o in recorded)


def test_the_human_seer_sees_the_card_in_a_round_with_an_agent(make_server):
    from playwright.sync_api import sync_playwright

    srv = make_server(**BASE, agents=["greedy"], labels=["A"], orders={"orders_room": {"seer": "human"}})
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        page = browser.new_context(viewport={"width": 1100, "height": 900}).new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        got = _messages(page)
        consent_to_game(page, srv.base + "/?pid=orders-solo")
        page.click("#start-round")
        page.wait_for_selector("#start-round", state="hidden", timeout=15000)
        (card,) = _play([page])
        browser.close()
    assert not errors, errors
    frames = [json.loads(m) for m in got if json.loads(m)["type"] == "s"]
    assert len(frames) > 20 and all(f["order"] in ("onion", "tomato") for f in frames)
    assert card > 100
