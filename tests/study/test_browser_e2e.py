"""End to end in real headless Chromium: a participant arrives from a Prolific-style URL, goes through
consent, demographics, the keyboard check and every round to the completion redirect; a second tab,
a held arrow key and a server killed mid-round along the way. The export is then checked."""

from __future__ import annotations

import io
import json
import time
import zipfile

import httpx
import numpy as np
import pandas as pd
import sqlalchemy as sa
from study_helpers import ADMIN, CHROMIUM, CHROMIUM_ARGS, EXPORT_HANG_GUARD_S, browser_marks, counts

from mesh.env import sprites
from mesh.env.engine import Engine
from mesh.env.render import render_png
from mesh.study.runner import free_port

ARGS = CHROMIUM_ARGS
pytestmark = browser_marks()

# Rounds shortened by the config: 4 s rounds at 100 ms steps, a 2 s practice, two layouts.
E2E = {"step_ms": 100.0, "round_s": 4.0, "tutorial_s": 2.0, "layouts": ["cramped_room", "coordination_ring"],
       "agents": ["greedy", "random"], "labels": ["A", "B"], "completion_code": "MESH-E2E", "require_pid": True,
       "flush_s": 0.2}
KEYS = ["ArrowLeft", "ArrowUp", "ArrowRight", "ArrowDown", " "]
STAY, LEFT = 4, 3


def _near(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 12) -> int:
    return int((np.abs(img[:, :, :3].astype(int) - np.array(rgb)).max(axis=2) <= tol).sum())


def _start(page) -> None:
    page.click("#start-round")
    page.wait_for_selector("#start-round", state="hidden", timeout=15000)
    page.locator("#game-canvas").click()


def _play(page, hold: bool = False) -> int:
    """Press keys until the round is over; with ``hold``, first hold ArrowLeft (with auto-repeat
    key-downs, as an OS sends them) for 0.6 s, release it and press nothing for 0.8 s."""
    _start(page)
    if hold:
        page.wait_for_timeout(700)  # the round starts 0.5 s after Start
        page.evaluate("window.dispatchEvent(new Event('blur')); window.dispatchEvent(new Event('focus'))")
        page.keyboard.down("ArrowLeft")
        for _ in range(18):
            page.wait_for_timeout(33)
            page.keyboard.down("ArrowLeft")  # a repeat: Playwright marks it repeat=true
        page.keyboard.up("ArrowLeft")
        page.wait_for_timeout(800)
    presses = 0
    deadline = time.monotonic() + 30
    while not page.locator("#round-done").is_visible():
        if time.monotonic() > deadline:
            page.screenshot(path="/tmp/e2e-fail.png")
            raise AssertionError("the round did not end: " + page.inner_text("#game-hint"))
        page.keyboard.press(KEYS[presses % len(KEYS)])
        presses += 1
        page.wait_for_timeout(60)
    return presses


def _canvas(page) -> np.ndarray:
    """The canvas's own pixels (not a screenshot, which a fractional page offset may resample)."""
    import base64

    from PIL import Image

    data = page.evaluate("document.getElementById('game-canvas').toDataURL('image/png')")
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(data.split(",", 1)[1]))).convert("RGB"))


def test_prolific_participant_completes_the_study(make_server, tmp_path):
    from playwright.sync_api import sync_playwright

    port = free_port()
    # /healthz stands in for Prolific's completion URL (https://app.prolific.com/submissions/complete?cc={code}).
    srv = make_server(**E2E, redirect_url=f"http://127.0.0.1:{port}/healthz?cc={{code}}", port=port)
    url = srv.base + "/?PROLIFIC_PID=5f0c9e1a2b3c4d5e6f708192&STUDY_ID=60aa11bb22cc33dd44ee55ff&SESSION_ID=sess-77"
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        ctx = browser.new_context(viewport={"width": 1100, "height": 1000})
        page = ctx.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        page.wait_for_selector("#view-consent:not([hidden])")
        assert "research study" in page.inner_text("#consent-text")
        # A second tab with the same link: the older one says so and offers to continue there.
        other = ctx.new_page()
        other.goto(url)
        other.wait_for_selector("#view-consent:not([hidden])")
        page.wait_for_selector("#view-elsewhere:not([hidden])")
        other.close()
        page.click("#take-over")
        page.wait_for_selector("#view-consent:not([hidden])")
        assert page.is_disabled("#consent-submit")
        page.check("#agree")
        page.click("#consent-submit")
        # Demographics: both answers needed.
        page.wait_for_selector("#view-demographics:not([hidden])")
        assert page.is_disabled("#demographics-submit")
        page.fill("#age", "34")
        assert page.is_disabled("#demographics-submit")
        page.check('input[name="gender"][value="Non-binary"]')
        page.click("#demographics-submit")
        page.wait_for_selector("#view-instructions:not([hidden])")
        assert "YOU" in page.inner_text("#instructions-text")
        page.click("#instructions-continue")
        # The keyboard check: every arrow key once.
        page.wait_for_selector("#view-check:not([hidden])")
        for k in ["ArrowLeft", "ArrowUp", "ArrowDown"]:
            page.keyboard.press(k)
        assert page.is_disabled("#check-submit")
        page.keyboard.press("ArrowRight")
        assert page.is_disabled("#check-submit")  # the space bar is checked too
        page.keyboard.press(" ")
        page.click("#check-submit")
        page.wait_for_selector("#view-game:not([hidden])")
        assert "Practice" in page.inner_text("#game-heading")
        _play(page)
        assert "Practice over" in page.inner_text("#round-done-text")
        page.click("#continue")

        # Before Start: the new round's kitchen is drawn (Overcooked-AI's sprites, as `mesh data show`
        # draws them), the HUD in the canvas above it, full time.
        page.wait_for_selector("#view-game:not([hidden])")
        page.wait_for_timeout(400)
        assert page.inner_text("#hud-time") == "Time left: 4 s" and page.inner_text("#hud-score") == "Soups: 0"
        before = _canvas(page)
        st = httpx.get(srv.base + "/api/state", headers={"Authorization": "Bearer " + page.evaluate(
            "JSON.parse(localStorage.getItem('meshSession')).token")}).json()["stage"]
        eng = Engine(st["layout"]["name"])
        w, h = eng.layout.width, eng.layout.height
        cell = before.shape[1] // w
        assert cell % sprites.FRAME == 0  # the 15-pixel art enlarged by a whole factor
        top = round(cell * 0.9)
        ref = np.asarray(render_png(eng.layout, eng.reset(1), scale=cell).convert("RGB")).astype(int)
        kitchen = before[top: top + h * cell].astype(int)
        assert kitchen.shape == ref.shape
        differs = np.abs(kitchen - ref).max(axis=2) > 8
        assert differs.mean() < 0.015, "the browser kitchen differs from render_png's"  # only the YOU frame
        human = st["human_index"]
        x, y = eng.layout.xy(int(eng.reset(1).pos[0, human]))
        assert differs[y * cell:(y + 1) * cell, x * cell:(x + 1) * cell].sum() == differs.sum() > 0
        hud = before[:top]
        assert _near(hud, (255, 255, 255), 40) > 200  # the HUD's text is drawn in the canvas
        for colour in sprites.hat_colours():  # both hats in the HUD and on the chefs
            assert _near(hud, colour, 4) > 10 and _near(kitchen, colour, 4) > 50

        # A held arrow key (with auto-repeats), then release: the chef stops at once.
        _play(page, hold=True)
        assert page.inner_text("#progress") == "Rounds played: 1 of 4"  # counted on the round-over screen
        page.click("#continue")

        # The server is killed mid-round: the page says it is reconnecting, and resumes once it is back.
        rounds_played, prefs, killed = 1, 0, False
        for _ in range(40):
            page.wait_for_timeout(100)
            if page.locator("#view-game").is_visible() and page.is_visible("#start-round"):
                if not killed:
                    _start(page)
                    page.wait_for_timeout(700)
                    srv.kill()
                    page.wait_for_selector("#reconnecting:not([hidden])", timeout=10000)
                    srv.start()
                    page.wait_for_selector("#reconnecting", state="hidden", timeout=60000)
                    page.wait_for_selector("#start-round:not([hidden])", timeout=10000)
                    killed = True
                    continue
                _play(page)
                rounds_played += 1
                page.click("#continue")
            elif page.locator("#view-likert").is_visible():
                for q in range(1, 5):
                    page.check(f'input[name="q{q}"][value="{(q % 5) + 1}"]')
                page.click("#likert-submit")
                page.wait_for_selector("#view-likert", state="hidden")
            elif page.locator("#view-preference").is_visible():
                page.locator(".pref-option").first.click()
                prefs += 1
                page.wait_for_selector("#view-preference", state="hidden")
            elif page.locator("#view-done").is_visible():
                break
        assert page.inner_text("#done-code") == "MESH-E2E"
        assert "Thank you for taking part" in page.inner_text("#debrief-text")
        page.wait_for_url("**/healthz?cc=MESH-E2E", timeout=15000)  # the completion redirect
        browser.close()
    assert rounds_played == 4 and prefs == 2 and killed
    assert not errors, errors
    pid = "5f0c9e1a2b3c4d5e6f708192"

    c = counts(srv.db_url)
    assert c["running_steps"] == 0
    assert c["participants"] == 1 and c["rounds_done"] == 4 and c["tutorials_done"] == 1
    assert c["answers"] == 4 + 4 + 2  # consent, demographics, instructions, check, 4 questionnaires, 2 preferences
    assert all(n == k for n, k in c["steps_per_done_round"])
    eng = sa.create_engine(srv.db_url)
    with eng.connect() as conn:
        aborted_rows = conn.execute(sa.text("select n_steps, soups, key_presses, focus_losses, finished_at, started_at "
                                            "from rounds where status='aborted'")).all()
        aborted = len(aborted_rows)
        first = conn.execute(sa.text("select id, agent_index, focus_losses, focus_events from rounds "
                                     "where status='done' and kind='round' order by round_index limit 1")).one()
        steps = conn.execute(sa.text("select t, a0, a1, keys from steps where round_id = :r order by t"),
                             {"r": first.id}).all()
    eng.dispose()
    assert aborted == 1  # the attempt the kill interrupted, kept ...
    # ... with the summary of its last flush (steps are flushed every 0.2 s here)
    n_steps, soups, presses, losses, finished, started = aborted_rows[0]
    assert n_steps >= 1 and soups is not None and presses is not None and losses is not None
    assert finished is not None and finished >= started
    assert first.focus_losses == 1 and [e[1] for e in json.loads(first.focus_events)] == ["blur", "focus"]
    human = 1 - first.agent_index
    acts = [s[1 + human] for s in steps]
    keys = [json.loads(s[3]) for s in steps]
    t_down = next(t for t, k in enumerate(keys) if any(e[0] == "ArrowLeft" for e in k))
    t_up = next(t for t, k in enumerate(keys) if any(e[0] == "up:ArrowLeft" for e in k))
    assert sum(e[0] == "ArrowLeft" for k in keys[: t_up + 1] for e in k) == 1  # auto-repeats are not sent
    assert t_up - t_down >= 4 and all(a == LEFT for a in acts[t_down:t_up]), acts[t_down: t_up + 1]  # held: walks
    quiet = [t for t in range(t_up, t_up + 6) if not keys[t]]
    assert len(quiet) >= 5 and all(acts[t] == STAY for t in quiet), acts[t_up: t_up + 6]  # released: stops at once

    # The export carries the Prolific ids, demographics, labels, positions and soups.
    r = httpx.get(srv.base + "/admin/export.zip", headers={"Authorization": f"Bearer {ADMIN}"},
                  timeout=EXPORT_HANG_GUARD_S)
    assert r.status_code == 200
    z = zipfile.ZipFile(io.BytesIO(r.content))
    parts = pd.read_csv(z.open("participants.csv"))
    rounds = pd.read_csv(z.open("rounds.csv"))
    me = parts.set_index("participant").loc[pid]
    assert me["study_id"] == "60aa11bb22cc33dd44ee55ff" and me["session_id"] == "sess-77"
    assert me["age"] == 34 and me["gender"] == "Non-binary" and bool(me["completed"])
    assert me["screen_width"] == 1100 and me["completion_code"] == "MESH-E2E"
    assert len(rounds) == 4 and set(rounds["label"]) == {"A", "B"}
    assert rounds["layout_position"].tolist() == [0, 0, 1, 1] and rounds["soups"].ge(0).all()
    assert (rounds["study_id"] == "60aa11bb22cc33dd44ee55ff").all()
    assert rounds["aborted_attempts"].sum() == 1 and rounds["attempt"].max() == 1
    prog = httpx.get(srv.base + "/admin/progress.json", headers={"Authorization": f"Bearer {ADMIN}"}).json()
    assert prog["n_completed"] == 1 and prog["rounds_done"] == 4


def test_a_phone_is_stopped_before_consent(make_server):
    """A touch-only device (an emulated phone) is told the study needs a computer before any session,
    so no participant (and no counterbalancing slot) is created."""
    from playwright.sync_api import sync_playwright

    srv = make_server(**E2E)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        phone = browser.new_context(viewport={"width": 390, "height": 844}, is_mobile=True, has_touch=True)
        page = phone.new_page()
        page.goto(srv.base + "/?PROLIFIC_PID=5f0c9e1a2b3c4d5e6f708193")
        page.wait_for_selector("#view-error:not([hidden])")
        assert page.evaluate("matchMedia('(pointer: coarse)').matches")
        assert "desktop or laptop" in page.inner_text("#error-text")
        assert page.is_hidden("#view-consent")
        desk = browser.new_context(viewport={"width": 1100, "height": 900}).new_page()
        desk.goto(srv.base + "/?PROLIFIC_PID=5f0c9e1a2b3c4d5e6f708194")
        desk.wait_for_selector("#view-consent:not([hidden])")
        browser.close()
    assert counts(srv.db_url)["participants"] == 1  # only the computer's
