"""End to end in real headless Chromium: a scripted participant completes a (shortened) study."""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np
import pytest
import sqlalchemy as sa
from study_helpers import ADMIN, counts

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed at /usr/bin/chromium"),
]

# Rounds shortened by the config: 3 s rounds at 100 ms steps, a 2 s tutorial, two layouts.
E2E = {"step_ms": 100.0, "round_s": 3.0, "tutorial_s": 2.0, "layouts": ["cramped_room", "coordination_ring"],
       "agents": ["greedy", "random"], "labels": ["A", "B"], "completion_code": "MESH-E2E",
       "redirect_url": ""}
KEYS = ["ArrowLeft", "ArrowUp", "ArrowRight", "ArrowDown", " "]


def _near(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 12) -> int:
    return int((np.abs(img[:, :, :3].astype(int) - np.array(rgb)).max(axis=2) <= tol).sum())


def _play(page, shots: list) -> int:
    """Press keys until the round is over; returns the presses. Takes one canvas screenshot mid-round."""
    page.click("#start-round")
    page.wait_for_selector("#start-round", state="hidden", timeout=15000)
    page.locator("#game-canvas").click()
    presses = 0
    deadline = time.monotonic() + 30
    while not page.locator("#round-done").is_visible():
        assert time.monotonic() < deadline, "the round did not end"
        page.keyboard.press(KEYS[presses % len(KEYS)])
        presses += 1
        if presses == 8 and not shots:
            shots.append(page.locator("#game-canvas").screenshot())
        page.wait_for_timeout(60)
    return presses


def test_scripted_participant_completes_the_study(make_server, tmp_path):
    from PIL import Image
    from playwright.sync_api import sync_playwright

    srv = make_server(**E2E)
    shots: list[bytes] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        page = browser.new_page(viewport={"width": 1000, "height": 900})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(srv.base + "/?pid=e2e-participant")
        page.wait_for_selector("#view-consent:not([hidden])")
        assert page.is_disabled("#consent-submit")
        page.check("#agree")
        page.click("#consent-submit")
        page.click("#instructions-continue")
        page.wait_for_selector("#view-game:not([hidden])")
        assert "Practice" in page.inner_text("#game-heading")
        _play(page, shots)
        page.click("#continue")
        # Reload in the middle of the first main round: the page resumes there and the round restarts.
        page.wait_for_selector("#view-game:not([hidden])")
        page.click("#start-round")
        page.wait_for_selector("#start-round", state="hidden", timeout=15000)
        page.wait_for_timeout(800)
        page.reload()
        page.wait_for_selector("#view-game:not([hidden])")
        assert "Partner" in page.inner_text("#game-heading") and page.is_visible("#start-round")
        rounds_played = 0
        prefs = 0
        for _ in range(20):
            page.wait_for_timeout(100)
            if page.locator("#view-game").is_visible():
                _play(page, shots)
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
        # A reload at the end resumes the finished session (same code, no new participant).
        page.reload()
        page.wait_for_selector("#view-done:not([hidden])")
        browser.close()
    assert rounds_played == 4 and prefs == 2
    assert not errors, errors

    c = counts(srv.db_url)
    assert c["orphan_steps"] == 0  # the interrupted attempt left no steps behind
    assert c["participants"] == 1 and c["rounds_done"] == 4 and c["tutorials_done"] == 1
    assert c["answers"] == 2 + 4 + 2  # consent, instructions, 4 questionnaires, 2 preferences
    assert all(n == k for n, k in c["steps_per_done_round"])
    assert sum(k for _, k in c["steps_per_done_round"]) == 4 * 30 + sum(
        n for n, _ in c["steps_per_done_round"] if n != 30)
    eng = sa.create_engine(srv.db_url)
    with eng.connect() as conn:
        keyed = conn.execute(sa.text("select r.key_presses, r.flagged from rounds r where r.status='done' "
                                     "and r.kind='round'")).all()
        sample = conn.execute(sa.text("select keys from steps where keys != '[]' limit 1")).scalar_one()
    eng.dispose()
    assert all(k >= 10 and not f for k, f in keyed), keyed
    assert '"Arrow' in sample or '" "' in sample  # key presses logged with both clocks
    import httpx

    prog = httpx.get(srv.base + "/admin/progress.json", params={"token": ADMIN}).json()
    assert prog["n_completed"] == 1 and prog["rounds_done"] == 4

    # The screenshot shows the kitchen: counters, floor, both chefs (checked by pixels).
    img = np.asarray(Image.open(io.BytesIO(shots[0])).convert("RGB"))
    (tmp_path / "game.png").write_bytes(shots[0])
    assert img.shape[0] > 150 and img.shape[1] > 200
    assert _near(img, (0xA0, 0x70, 0x3C)) > 2000, "no counters drawn"
    assert _near(img, (0xE9, 0xE4, 0xD8)) > 2000, "no floor drawn"
    assert _near(img, (0x2C, 0x6F, 0xD6)) > 200, "the participant's chef is missing"
    assert _near(img, (0xD6, 0x4B, 0x2C)) > 200, "the agent's chef is missing"
    assert _near(img, (0x3B, 0x3B, 0x3B)) > 200, "no pot drawn"
