"""Two real headless Chromium browsers (two contexts: two people) go through the lobby into one
round together: both see the same kitchen at every step, each with their own chef marked, and the
exported trial of their game replays exactly."""

from __future__ import annotations

import io
import json
import tempfile
import time
import zipfile
from pathlib import Path

import httpx
import numpy as np
from study_helpers import ADMIN, CHROMIUM, CHROMIUM_ARGS, EXPORT_HANG_GUARD_S, browser_marks

from mesh.data.replay import replay_trial
from mesh.data.trials import read_store
from mesh.study.browser_flow import consent_to_game

ARGS = CHROMIUM_ARGS
pytestmark = browser_marks()
PAIRS = {"mode": "human-human", "step_ms": 100.0, "round_s": 4.0, "tutorial": False, "demographics": False,
         "device_check": False, "layouts": ["cramped_room"], "pair_layouts": ["cramped_room"],
         "completion_code": "MESH-PAIR", "flush_s": 0.2, "pair_countdown_s": 2.0}
KEYS = ["ArrowLeft", "ArrowUp", "ArrowRight", "ArrowDown", " "]


def _frames(page) -> dict:
    """Every WebSocket message the page receives, by type: {"round": [...], "s": {t: state}}."""
    got: dict = {"round": [], "s": {}, "lobby": []}

    def on_ws(ws):
        def on_frame(payload):
            m = json.loads(payload)
            if m["type"] == "s":
                got["s"][m["t"]] = m["state"]
            elif m["type"] in got:
                got[m["type"]].append(m)
        ws.on("framereceived", on_frame)

    page.on("websocket", on_ws)
    return got


def test_two_browsers_play_one_round_together(make_server):
    from playwright.sync_api import sync_playwright

    srv = make_server(**PAIRS)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        pages, seen, errors = [], [], []
        for name in ("pa", "pb"):
            ctx = browser.new_context(viewport={"width": 1100, "height": 900})
            page = ctx.new_page()
            page.on("pageerror", lambda e: errors.append(str(e)))
            seen.append(_frames(page))
            consent_to_game(page, srv.base + f"/?pid=pair-{name}")
            assert page.inner_text("#game-heading") == "Round with another participant"
            assert page.inner_text("#title") == "Cooking together" == page.title()  # the mode's texts
            assert page.inner_text("#start-round") == "Find a partner"
            pages.append(page)
        # The first one waits in the lobby, with the time waited shown and counting.
        pages[0].click("#start-round")
        pages[0].wait_for_selector("#lobby:not([hidden])")
        pages[0].wait_for_timeout(1300)
        assert int(pages[0].inner_text("#lobby-wait")) >= 1 and "120 s" in pages[0].inner_text("#lobby-limit")
        pages[1].click("#start-round")
        for p in pages:
            p.wait_for_selector("#start-round", state="hidden", timeout=15000)
            p.wait_for_selector("#lobby", state="hidden", timeout=15000)
        # Paired: a countdown on the kitchen and in the tab's title before the first step, then the title is back.
        pages[0].wait_for_function("() => document.body.dataset.countdown === 'on'", timeout=5000)
        pages[0].wait_for_function("() => document.title.startsWith('\u25B6 Your round starts in')", timeout=3000)
        for p in pages:
            p.wait_for_function("() => document.body.dataset.countdown === undefined", timeout=10000)
            assert p.title() == "Cooking together"
        deadline, presses = time.monotonic() + 40, 0
        while not all(p.locator("#round-done").is_visible() for p in pages):
            assert time.monotonic() < deadline, "the round did not end"
            for k, p in enumerate(pages):
                if not p.locator("#round-done").is_visible():
                    p.keyboard.press(KEYS[(presses + 2 * k) % len(KEYS)])
            presses += 1
            pages[0].wait_for_timeout(50)
        texts = [p.inner_text("#round-done-text") for p in pages]
        for p in pages:
            p.click("#continue")
            p.wait_for_selector("#view-done:not([hidden])")
            assert p.inner_text("#done-code") == "MESH-PAIR"
        browser.close()
    assert not errors, errors
    assert texts[0] == texts[1] and texts[0].startswith("Round over.")
    # One game: each browser was told its own chef (0 and 1); both saw the same kitchen at every step.
    assert sorted(s["round"][0]["human_index"] for s in seen) == [0, 1]
    assert all(s["round"][0]["label"] == "Partner" for s in seen) and len(seen[0]["lobby"]) == 1
    n_steps = 40
    for s in seen:
        assert set(s["s"]) == set(range(n_steps + 1))
    assert seen[0]["s"] == seen[1]["s"]

    # The export: the game is one trial that replays exactly, with the states both browsers saw.
    r = httpx.get(srv.base + "/admin/export.zip", headers={"Authorization": f"Bearer {ADMIN}"},
                  timeout=EXPORT_HANG_GUARD_S)
    assert r.status_code == 200
    z = zipfile.ZipFile(io.BytesIO(r.content))
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "trials.npz").write_bytes(z.read("trials.npz"))
        (trial,) = read_store(Path(tmp) / "trials.npz")
    assert trial.trial_id.startswith("cramped_room-pair-") and trial.n_steps == n_steps
    rep = replay_trial(trial)
    assert rep.state_match.all() and rep.reward_match.all()
    chef0 = [s for s in seen if s["round"][0]["human_index"] == 0][0]
    final = chef0["s"][n_steps]
    assert [int(v) for v in trial.states.pos[-1]] == [final["p"][0][0], final["p"][1][0]]
    assert (np.count_nonzero(trial.actions != 4, axis=0) > 3).all()  # both chefs were driven by their keys
    pairs = __import__("pandas").read_csv(z.open("pair_rounds.csv"))
    assert sorted(pairs["participant"]) == ["pair-pa", "pair-pb"] and set(pairs["trial_id"]) == {trial.trial_id}
    assert sorted(pairs["chef"]) == [0, 1] and (pairs["key_presses"] > 3).all()


def test_partner_leaves_then_lobby_times_out_in_the_browser(make_server):
    from playwright.sync_api import sync_playwright

    srv = make_server(**{**PAIRS, "round_s": 10.0, "lobby_timeout_s": 5.0})
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        pages, errors = [], []
        for name in ("la", "lb"):
            ctx = browser.new_context(viewport={"width": 1100, "height": 900})
            page = ctx.new_page()
            page.on("pageerror", lambda e: errors.append(str(e)))
            consent_to_game(page, srv.base + f"/?pid=leave-{name}")
            page.click("#start-round")
            pages.append(page)
        stays, leaves = pages
        stays.wait_for_selector("#lobby", state="hidden", timeout=15000)
        stays.wait_for_timeout(1500)  # mid-round
        leaves.context.close()
        stays.wait_for_selector("#lobby:not([hidden])", timeout=10000)  # re-queued
        assert "Your partner left, so this round has ended" in stays.inner_text("#game-hint")
        assert stays.inner_text("#hud-time") == "Time left: 10 s"
        stays.wait_for_selector("#view-done:not([hidden])", timeout=15000)  # nobody came within 5 s
        assert "No other participant became free" in stays.inner_text("#done-ended")
        assert stays.inner_text("#done-code") == "MESH-PAIR"
        browser.close()
    assert not errors, errors
