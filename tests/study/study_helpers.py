"""Shared helpers for the study tests: database counts and a bot run."""

from __future__ import annotations

import asyncio
import time

import sqlalchemy as sa

from mesh.study.bot import Bot

FAST = {"step_ms": 20.0, "round_s": 0.6, "tutorial_s": 0.3, "layouts": ["cramped_room", "forced_coordination"],
        "agents": ["greedy", "random"], "labels": ["A", "B"], "flush_s": 0.2, "pair_countdown_s": 0.5,
        "new_sessions_per_client_per_minute": 1000}  # every test client is 127.0.0.1
ADMIN = "test-admin-token"
# a hang guard, not a timing bound: an export runs below the games' priority, and on a host kept busy
# at load 10 it takes minutes
EXPORT_HANG_GUARD_S = 600


def counts(db_url: str) -> dict:
    eng = sa.create_engine(db_url)
    with eng.connect() as c:
        q = lambda sql: c.execute(sa.text(sql)).all()  # noqa: E731
        out = {
            "participants": q("select count(*) from participants")[0][0],
            "rounds_done": q("select count(*) from rounds where status='done' and kind='round'")[0][0],
            "tutorials_done": q("select count(*) from rounds where status='done' and kind='tutorial'")[0][0],
            "answers": q("select count(*) from answers")[0][0],
            "steps_per_done_round": [tuple(r) for r in q(
                "select r.n_steps, count(s.id) from rounds r left join steps s on s.round_id = r.id "
                "where r.status='done' group by r.id")],
            "running_steps": q("select count(*) from steps s join rounds r on s.round_id = r.id "
                               "where r.status = 'running'")[0][0],
        }
    eng.dispose()
    return out


def run_bot(base: str, pid: str | None = None, **kw):
    kw.setdefault("label_agents", {"A": "greedy", "B": "random"})
    return asyncio.run(Bot(base, pid, **kw).run())


async def resume(bot: Bot, token: str):
    """Run ``bot`` on an existing session (its stored token, as a reloaded browser would)."""
    orig = bot._post

    async def post(client, path, body):
        if path == "/api/session":
            body = {**body, "token": token}
        return await orig(client, path, body)

    bot._post = post
    return await bot.run()


def assert_trials_replay(path) -> None:
    """Every exported trial's stored steps replay exactly under the engine."""
    import numpy as np

    from mesh.data.trials import read_store
    from mesh.env.engine import Engine

    for tr in read_store(path):
        eng = Engine(tr.layout)
        s = tr.states.select(0)
        for t in range(tr.n_steps):
            eng.step(s, tr.actions[t : t + 1].astype(np.int64))
            s.t[:] = t + 1
            assert s.equals(tr.states.select(t + 1)), (tr.trial_id, t)


# Debian's Chromium, as every browser test launches it (headless, no network chatter).
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]


def browser_marks() -> list:
    """``pytestmark`` of a browser test module: marked ``browser``, skipped without Chromium."""
    from pathlib import Path

    import pytest

    return [pytest.mark.browser,
            pytest.mark.skipif(not Path(CHROMIUM).exists(),
                               reason="Debian's chromium is not installed at /usr/bin/chromium")]


# ---- the order card in a real browser (tests/study/test_browser_orders.py, test_browser_hidden.py) ----

ORDER_CARD = [255, 248, 225]  # the order card's cream (game.js drawOrder)


def ws_messages(page) -> list[str]:
    """The text of every WebSocket message the page receives."""
    got: list[str] = []
    page.on("websocket", lambda ws: ws.on("framereceived", got.append))
    return got


def card_pixels(page) -> int:
    """How many pixels of the canvas's HUD band have the card's colour."""
    return page.evaluate("""(card) => {
        const c = document.querySelector('canvas'), ctx = c.getContext('2d');
        const h = Math.round(c.height * 0.2), d = ctx.getImageData(0, 0, c.width, h).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4) if (d[i] === card[0] && d[i + 1] === card[1] && d[i + 2] === card[2]) n++;
        return n;
    }""", ORDER_CARD)


def play_round(pages, seconds: float = 30.0) -> list[int]:
    """Press keys until the round is over on every page; the card pixels seen on each page (max)."""
    deadline, presses, card = time.monotonic() + seconds, 0, [0] * len(pages)
    while not all(p.locator("#round-done").is_visible() for p in pages):
        assert time.monotonic() < deadline, "the round did not end"
        for k, p in enumerate(pages):
            if not p.locator("#round-done").is_visible():
                card[k] = max(card[k], card_pixels(p))
                p.keyboard.press(["ArrowLeft", "ArrowUp", " ", "ArrowRight"][(presses + k) % 4])
        presses += 1
        pages[0].wait_for_timeout(60)
    return card
