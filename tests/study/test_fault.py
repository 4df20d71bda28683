"""SIGKILL during a round, then restart: nothing completed is lost, the interrupted attempt keeps
all but (at most) its last second of steps, and the participant goes on."""

from __future__ import annotations

import asyncio
import json

import httpx
import sqlalchemy as sa
import websockets
from study_helpers import counts, resume, run_bot

from mesh.study.bot import Bot
from mesh.study.export import load_tidy
from mesh.study.runner import ServerProcess


def _snapshot(db_url: str) -> dict:
    eng = sa.create_engine(db_url)
    with eng.connect() as c:
        rounds = sorted(tuple(r) for r in c.execute(sa.text(
            "select participant_id, stage_index, soups, n_steps from rounds where status='done'")))
        answers = sorted(tuple(r) for r in c.execute(sa.text("select participant_id, stage_index, payload from answers")))
        steps = c.execute(sa.text("select count(*) from steps s join rounds r on r.id = s.round_id "
                                  "where r.status='done'")).scalar_one()
    eng.dispose()
    return {"rounds": rounds, "answers": answers, "steps": steps}


def _interrupted_steps(db_url: str) -> list[tuple]:
    eng = sa.create_engine(db_url)
    with eng.connect() as c:
        rows = c.execute(sa.text("select r.status, r.attempt, count(s.id) from rounds r left join steps s "
                                 "on s.round_id = r.id where r.status != 'done' group by r.id")).all()
    eng.dispose()
    return [tuple(r) for r in rows]


def test_sigkill_mid_round_loses_nothing_completed(make_server, tmp_path):
    db = f"sqlite:///{tmp_path}/fault.db"
    srv = make_server(db, round_s=2.0, tutorial_s=0.3, step_ms=20.0, flush_s=1.0)
    # Participant 1 plays the first layout (two rounds, questionnaires, preference), then the kill comes mid-round.
    bot = Bot(srv.base, "fault-1", max_stages=10, label_agents={"A": "greedy", "B": "random"})
    res = asyncio.run(bot.run())
    assert not res.error and len(res.rounds) == 2
    token = bot.token

    async def mid_round():
        url = srv.base.replace("http", "ws") + "/ws?token=" + token
        async with websockets.connect(url) as ws:
            await ws.send('{"type":"start"}')
            n = 0
            while n < 60:  # well into the round: some step batches are already in the database
                if json.loads(await asyncio.wait_for(ws.recv(), 10))["type"] == "s":
                    n += 1
            before = _snapshot(db)
            srv.kill()
            return before, n

    before, frames = asyncio.run(mid_round())
    assert before["rounds"] and before["answers"]
    # Restart on the same database.
    srv2 = ServerProcess(db, admin_token="fault-admin-token", round_s=2.0, tutorial_s=0.3, step_ms=20.0,
                         layouts=["cramped_room", "forced_coordination"], agents=["greedy", "random"],
                         labels=["A", "B"], flush_s=0.2).start()
    try:
        after = _snapshot(db)
        assert after == before  # every completed round, its steps and every answer survived
        # The interrupted attempt is kept, aborted, with every step but at most the last second's (50 steps).
        [(status, attempt, kept)] = _interrupted_steps(db)
        assert status == "aborted" and attempt == 0 and frames - 50 <= kept <= frames, (kept, frames)
        assert counts(db)["running_steps"] == 0
        st = httpx.get(srv2.base + "/api/state", headers={"Authorization": f"Bearer {token}"}).json()
        assert st["stage"]["kind"] == "round"  # the interrupted round is to be played again
        bot2 = Bot(srv2.base, "fault-1", label_agents={"A": "greedy", "B": "random"})
        bot2.token = token
        # Resume with the stored token (the session endpoint accepts pid + token).
        res2 = asyncio.run(resume(bot2, token))
        assert res2.completed, res2.error
        tidy = load_tidy(db)
        assert len(tidy["rounds"]) == 4 and tidy["rounds"]["round_index"].tolist() == [0, 1, 2, 3]
        assert len(tidy["preferences"]) == 2
        assert not run_bot(srv2.base, "fault-2", max_stages=4).error
    finally:
        srv2.stop()
