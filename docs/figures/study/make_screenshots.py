"""Regenerate the study page screenshots of docs/study.md: ``python docs/figures/study/make_screenshots.py``.

A study server on 127.0.0.1 (a temporary SQLite database) and headless Debian Chromium: a
human-agent round in cramped_room and in forced_coordination (the greedy agent as partner, the
participant pressing a fixed key sequence), and a round of two participants (two browsers) paired
in cramped_room. Each picture is the game view a few seconds into the round.
"""

from __future__ import annotations

import secrets
import sys
import tempfile
from pathlib import Path

from mesh.study.browser_flow import consent_to_game
from mesh.study.runner import ServerProcess

HERE = Path(__file__).parent
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
COMMON = {"step_ms": 150.0, "round_s": 30.0, "tutorial": False, "demographics": False, "device_check": False,
          "flush_s": 0.2}
KEYS = ["ArrowRight", "ArrowUp", " ", "ArrowLeft", "ArrowDown", " ", "ArrowLeft", "ArrowUp", " "]


def _play(pages, seconds: float) -> None:
    for k in range(int(seconds / 0.3)):
        for j, p in enumerate(pages):
            p.keyboard.press(KEYS[(k + 3 * j) % len(KEYS)])
        pages[0].wait_for_timeout(300)


def agent_rounds(browser, tmp: Path) -> None:
    for layout in ("cramped_room", "forced_coordination"):
        cfg = {**COMMON, "layouts": [layout], "agents": ["greedy"], "labels": ["A"]}
        with ServerProcess(f"sqlite:///{tmp}/{layout}.db", admin_token=secrets.token_urlsafe(24), **cfg) as srv:
            page = browser.new_page(viewport={"width": 900, "height": 900})
            consent_to_game(page, srv.base + "/?pid=screenshot")
            page.click("#start-round")
            page.wait_for_selector("#start-round", state="hidden", timeout=15000)
            page.locator("#game-canvas").click()
            _play([page], 6.0)
            page.locator("#view-game").screenshot(path=str(HERE / f"round_{layout}.png"))
            page.close()


def pair_round(browser, tmp: Path) -> None:
    cfg = {**COMMON, "mode": "human-human", "layouts": ["cramped_room"], "pair_layouts": ["cramped_room"]}
    with ServerProcess(f"sqlite:///{tmp}/pairs.db", admin_token=secrets.token_urlsafe(24), **cfg) as srv:
        pages = []
        for name in ("a", "b"):
            page = browser.new_context(viewport={"width": 900, "height": 900}).new_page()
            consent_to_game(page, srv.base + f"/?pid=screenshot-{name}")
            page.click("#start-round")
            pages.append(page)
        for p in pages:
            p.wait_for_selector("#lobby", state="hidden", timeout=30000)
            p.wait_for_function("document.getElementById('hud-time').textContent !== ''", timeout=30000)
        pages[0].wait_for_timeout(3500)  # the pair round's countdown
        for p in pages:
            p.locator("#game-canvas").click()
        _play(pages, 5.0)
        pages[0].locator("#view-game").screenshot(path=str(HERE / "round_pair.png"))


def main() -> int:
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        agent_rounds(browser, Path(tmp))
        pair_round(browser, Path(tmp))
        browser.close()
    print("wrote", ", ".join(sorted(p.name for p in HERE.glob("round_*.png"))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
