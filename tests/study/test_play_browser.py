"""``mesh play`` in real headless Chromium: the page is served by the command itself (a subprocess on
127.0.0.1), a person picks a kitchen and MESH's agent, plays with the keyboard and sees the score and the
agent's belief; then two agents are watched to the end of a round."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

import pytest
from study_helpers import CHROMIUM, CHROMIUM_ARGS, browser_marks

pytestmark = browser_marks()


@pytest.fixture
def play_server():
    """``mesh play --port 0`` with 6-second rounds; yields its URL, stops it at the end."""
    cmd = [sys.executable, "-m", "mesh", "play", "--port", "0", "--seconds", "6", "--layout", "cramped_room",
           "--layout", "asymmetric_advantages", "--agent", "gt-adapt", "--agent", "greedy", "--partner", "greedy"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert "serving on http://127.0.0.1:" in line, line + proc.stderr.read()
        yield line.split("serving on ", 1)[1].split()[0]
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def _wait(page, expression: str, timeout_s: float = 60.0):
    """The value of ``expression`` in the page once it is truthy (polled: the page's CSP allows no eval)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = page.evaluate(expression)
        if value or value == 0 and value is not False:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{expression} stayed false; the page says: {page.inner_text('#play-hint')}")
        page.wait_for_timeout(100)


def test_a_person_plays_with_mesh_and_sees_its_belief_then_watches_two_agents(play_server, tmp_path):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1100, "height": 620})
        page.goto(play_server)
        page.wait_for_selector("body[data-ready='yes']")
        assert page.locator("#layout option").all_inner_texts() == ["cramped_room", "asymmetric_advantages"]
        assert page.locator("#partner option").all_inner_texts() == ["you", "greedy"]
        page.select_option("#layout", "cramped_room")
        page.select_option("#agent", "gt-adapt")
        page.select_option("#agent-index", "1")  # the person is chef 0
        page.click("#start")
        first = _wait(page, "window.MeshPlay.last && window.MeshPlay.last.state.p[0][0]")
        page.locator("#game-canvas").click()
        cells = {first}
        for key in ["ArrowRight", "ArrowDown", "ArrowLeft", "ArrowUp", "ArrowRight", " ", "ArrowDown", "ArrowLeft"]:
            page.keyboard.press(key)
            page.wait_for_timeout(200)
            cells.add(page.evaluate("window.MeshPlay.last.state.p[0][0]"))
        assert len(cells) > 1, "the person's chef never moved"
        # the belief panel: MESH's own belief over the pool's classes, a number per class summing to 1
        assert page.locator("#belief").is_visible()
        labels = page.locator(".belief-label").all_inner_texts()
        assert [t.split()[0] for t in labels] == ["cook", "server"]
        belief = page.evaluate("window.MeshPlay.last.belief")
        assert len(belief) == 2 and abs(sum(belief) - 1) < 1e-3
        assert page.inner_text("#score").startswith("Soups: ")
        page.screenshot(path=str(tmp_path / "mesh-play.png"))
        if os.environ.get("MESH_PLAY_SCREENSHOT"):  # docs/figures/play.png was taken this way
            shutil.copy(tmp_path / "mesh-play.png", os.environ["MESH_PLAY_SCREENSHOT"])
        done = _wait(page, "window.MeshPlay.done", 30)
        assert done["soups"] >= 0 and "Round over" in page.inner_text("#play-hint")
        assert page.evaluate("window.MeshPlay.last.t") == 40  # 6 s of 150 ms steps

        # two agents watched: no keyboard, no belief asked for, the round plays to its end
        page.select_option("#agent", "greedy")
        page.select_option("#partner", "greedy")
        page.uncheck("#show-belief")
        page.click("#start")
        _wait(page, "window.MeshPlay.rounds === 2", 30)
        assert page.evaluate("window.MeshPlay.frames") >= 40  # a frame per step, drawn as the round played
        assert page.evaluate("window.MeshPlay.last.belief") is None
        assert not page.locator("#belief").is_visible()
        browser.close()
