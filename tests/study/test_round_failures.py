"""A failure inside a round ends it for everyone in it with one sentence and a kept attempt, and the
connection stays; a pairing that fails puts both back in the lobby with the time-out they had.
The failures are made by SQLite triggers that refuse the database write a step needs."""

from __future__ import annotations

import asyncio
import json
import time

import sqlalchemy as sa
import websockets

from mesh.study.bot import Bot

PAIR = {"mode": "human-human", "tutorial": False, "demographics": False, "device_check": False,
        "layouts": ["cramped_room"], "pair_layouts": ["cramped_room"], "round_s": 1.0}


def _sql(db_url: str, sql: str) -> list:
    eng = sa.create_engine(db_url)
    with eng.begin() as c:
        res = c.execute(sa.text(sql))
        rows = [dict(r._mapping) for r in res] if res.returns_rows else []
    eng.dispose()
    return rows


async def _messages(ws, until: str, timeout: float = 30) -> list[dict]:
    out = []
    while True:
        m = json.loads(await asyncio.wait_for(ws.recv(), timeout))
        out.append(m)
        if m["type"] == until:
            return out


def test_a_round_that_cannot_be_saved_is_kept_and_said_so(make_server, tmp_path):
    db = f"sqlite:///{tmp_path}/fail.db"
    srv = make_server(db, tutorial=False, demographics=False, device_check=False, round_s=0.6)
    bot = Bot(srv.base, "first", max_stages=2)  # consent and instructions: now at the first round
    assert not asyncio.run(bot.run()).error
    _sql(db, "CREATE TRIGGER refuse_done BEFORE UPDATE ON rounds WHEN NEW.status = 'done' "
             "BEGIN SELECT RAISE(ABORT, 'refused by the test'); END")

    async def play(tok: str) -> list[dict]:
        async with websockets.connect(srv.base.replace("http", "ws") + "/ws?token=" + tok) as ws:
            await ws.send('{"type":"start"}')
            got = await _messages(ws, "error")
            await ws.send('{"type":"ping"}')  # the connection stays
            got += await _messages(ws, "pong")
            return got

    got = asyncio.run(play(bot.token))
    err = next(m for m in got if m["type"] == "error")
    assert err["message"].startswith("The round could not be saved") and err["message"].endswith(".")
    assert got[-1]["type"] == "pong" and sum(m["type"] == "s" for m in got) >= 10
    time.sleep(0.5)
    (r,) = _sql(db, "select status, n_steps, soups, key_presses, finished_at from rounds")
    assert r["status"] == "aborted" and r["n_steps"] >= 25 and r["finished_at"] is not None
    assert _sql(db, "select count(*) as n from steps")[0]["n"] == r["n_steps"]  # every step kept



def test_a_failed_pairing_keeps_both_waiting_until_their_time_out(make_server, tmp_path):
    from test_pairs import _ready

    db = f"sqlite:///{tmp_path}/pairfail.db"
    srv = make_server(db, **PAIR, lobby_timeout_s=6.0, completion_code="WAITED")
    _sql(db, "CREATE TRIGGER refuse_pairs BEFORE INSERT ON rounds WHEN NEW.kind = 'pair' "
             "BEGIN SELECT RAISE(ABORT, 'refused by the test'); END")

    async def both() -> list[list[dict]]:
        tokens = [await _ready(srv.base, pid) for pid in ("wa", "wb")]

        async def one(tok: str, delay: float) -> list[dict]:
            await asyncio.sleep(delay)
            async with websockets.connect(srv.base.replace("http", "ws") + "/ws?token=" + tok) as ws:
                await ws.send('{"type":"join"}')
                return await _messages(ws, "ended", timeout=20)
        return await asyncio.gather(one(tokens[0], 0.0), one(tokens[1], 0.5))

    for got in asyncio.run(both()):
        kinds = [m["type"] for m in got]
        assert "error" in kinds and kinds[-1] == "ended", kinds
        err = next(m for m in got if m["type"] == "error")
        assert err["message"].startswith("The round with your partner could not start")
        back = [m for m in got[kinds.index("error"):] if m["type"] == "lobby"]
        assert back and back[0]["timeout_s"] < 6.0  # the wait goes on: the time-out is not restarted
        assert got[-1]["reason"] == "lobby_timeout"  # the time-out still came (it used to be cancelled for good)
    rows = _sql(db, "select ended, completed from participants")
    assert rows == [{"ended": "lobby_timeout", "completed": 1}] * 2
