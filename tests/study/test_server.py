"""The server's HTTP API, flow, data and security, against a real server subprocess."""

from __future__ import annotations

import asyncio
import json

import httpx
import pytest
import sqlalchemy as sa
import websockets
from study_helpers import ADMIN, EXPORT_HANG_GUARD_S, assert_trials_replay, counts, resume, run_bot

from mesh.study.bot import Bot
from mesh.study.export import export, load_tidy


def _session(base, **body):
    r = httpx.post(base + "/api/session", json=body)
    return r


def _auth(tok):
    return {"Authorization": f"Bearer {tok}"}


def test_health_static_and_admin_auth(shared_server):
    base = shared_server.base
    assert httpx.get(base + "/healthz").status_code == 200
    page = httpx.get(base + "/")
    assert page.status_code == 200 and "game-canvas" in page.text
    assert httpx.get(base + "/static/game.js").status_code == 200
    for path in ["/static/../server.py", "/static/..%2f..%2fstudy.toml", "/static/%2e%2e/%2e%2e/etc/passwd",
                 "/static/", "/etc/passwd", "/static/study.toml"]:
        assert httpx.get(base + path).status_code == 404, path
    for path in ["/admin/progress.json", "/admin/export.zip", "/admin/metrics"]:
        assert httpx.get(base + path).status_code == 401
        assert httpx.get(base + path, params={"token": ADMIN}).status_code == 401  # never from a URL
    for params in ({}, {"token": ADMIN}):  # the login form, whatever the URL says
        r = httpx.get(base + "/admin", params=params)
        assert r.status_code == 200 and "Researcher login" in r.text and "participants" not in r.text
    r = httpx.get(base + "/admin/progress.json", headers={"Authorization": f"Bearer {ADMIN}"})
    assert r.status_code == 200 and "participants" in r.json()


def test_flow_idempotency_and_isolation(shared_server):
    base = shared_server.base
    a = _session(base, pid="iso-a").json()
    b = _session(base, pid="iso-b").json()
    assert a["stage"]["kind"] == "consent" and a["token"] != b["token"]
    # The same pid without its token is refused; with it the session resumes.
    assert _session(base, pid="iso-a").status_code == 403
    assert _session(base, pid="iso-a", token=b["token"]).status_code == 403
    again = _session(base, pid="iso-a", token=a["token"]).json()
    assert again["stage_index"] == 0 and again["pid"] == "iso-a"
    assert _session(base, pid="../../etc").status_code == 400
    # Consent twice: the second is acknowledged as a duplicate and changes nothing.
    body = {"stage_index": 0, "kind": "consent", "answer": {"agree": True}}
    r1 = httpx.post(base + "/api/submit", json=body, headers=_auth(a["token"])).json()
    r2 = httpx.post(base + "/api/submit", json=body, headers=_auth(a["token"])).json()
    assert r1["stage_index"] == 1 and r2["duplicate"] and r2["stage_index"] == 1
    # Skipping ahead, the wrong kind, bad answers, no token.
    assert httpx.post(base + "/api/submit", json={"stage_index": 5, "kind": "likert", "answer": {"q": [1, 2, 3, 4]}},
                      headers=_auth(a["token"])).status_code == 409
    assert httpx.post(base + "/api/submit", json={"stage_index": 1, "kind": "consent", "answer": {}},
                      headers=_auth(a["token"])).status_code == 409
    assert httpx.post(base + "/api/submit", json=body).status_code == 401
    assert httpx.get(base + "/api/state", headers=_auth("x" * 40)).status_code == 401
    # b's state is untouched by a's submissions.
    assert httpx.get(base + "/api/state", headers=_auth(b["token"])).json()["stage_index"] == 0
    st = httpx.get(base + "/api/state", headers=_auth(a["token"])).json()
    assert "agent" not in json.dumps(st["stage"])  # participants see labels, not agent names


def test_a_bot_completes_and_every_step_is_stored(shared_server, tmp_path):
    res = run_bot(shared_server.base, "bot-full")
    assert res.completed, res.error
    assert len(res.rounds) == 4 and res.code
    url = shared_server.db_url
    c = counts(url)
    assert c["rounds_done"] >= 4 and c["tutorials_done"] >= 1
    assert all(n == k for n, k in c["steps_per_done_round"])  # every step of every round
    assert c["running_steps"] == 0
    tidy = load_tidy(url)
    rounds = tidy["rounds"][tidy["rounds"]["participant"] == "bot-full"]
    assert len(rounds) == 4 and rounds[["q1", "q2", "q3", "q4"]].notna().all().all()
    assert set(rounds["agent"]) == {"greedy", "random"} and rounds["key_presses"].sum() >= 10
    prefs = tidy["preferences"][tidy["preferences"]["participant"] == "bot-full"]
    assert len(prefs) == 2 and set(prefs["choice"]) <= {"greedy", "random"}
    from mesh.study.export import PARTICIPANT_COLUMNS, ROUND_COLUMNS

    assert list(tidy["participants"].columns) == PARTICIPANT_COLUMNS and list(tidy["rounds"].columns) == ROUND_COLUMNS
    me = tidy["participants"].set_index("participant").loc["bot-full"]
    assert 18 <= me["age"] <= 70 and me["gender"] and me["completed"] and me["completed_at"] > me["created_at"]
    assert rounds["layout_position"].tolist() == [0, 0, 1, 1] and set(rounds["label"]) == {"A", "B"}
    assert (rounds["attempt"] == 0).all() and (rounds["mesh_version"] != "").all()
    assert set(rounds["agent_hash"]) == {"builtin"}
    # The export's trials replay exactly under the engine.
    counts_out = export(url, tmp_path / "out")
    assert counts_out["trials"] >= 4 and (tmp_path / "out" / "rounds.parquet").exists()
    import pandas as pd

    sub = pd.read_csv(tmp_path / "out" / "subtasks.csv")
    assert {"team", "t", "player", "subtask", "layout", "split"} <= set(sub.columns) and len(sub) > 0
    assert_trials_replay(tmp_path / "out" / "trials.npz")  # the stored steps replay exactly
    r = httpx.get(shared_server.base + "/admin/export.zip", headers={"Authorization": f"Bearer {ADMIN}"},
                  timeout=EXPORT_HANG_GUARD_S)
    assert r.status_code == 200 and r.content[:2] == b"PK"
    assert r.headers["cache-control"] == "no-store" and r.headers["x-content-type-options"] == "nosniff"


def test_an_interrupted_round_is_kept_and_the_next_attempt_is_new(make_server):
    # The AI chef's position is counterbalanced too: slot 0 has the agent on chef 0 (the default is chef 1).
    srv = make_server(tutorial_s=3.0, step_ms=20.0, counterbalance_agent_index=True)
    bot = Bot(srv.base, "recon", max_stages=4)  # consent, demographics, instructions, keyboard check
    assert not asyncio.run(bot.run()).error
    tok = bot.token

    async def scenario():
        async with httpx.AsyncClient(base_url=srv.base) as client:
            url = srv.base.replace("http", "ws") + "/ws?token=" + tok
            async with websockets.connect(url) as ws:
                await ws.send('{"type":"start"}')
                n = 0
                while n < 20:
                    if json.loads(await asyncio.wait_for(ws.recv(), 10))["type"] == "s":
                        n += 1
            await asyncio.sleep(0.5)  # the server notices the drop and stores the attempt as aborted
            return (await client.get("/api/state", headers=_auth(tok))).json()

    st2 = asyncio.run(scenario())
    assert st2["stage"]["kind"] == "tutorial"
    eng = sa.create_engine(srv.db_url)
    with eng.connect() as c:
        aborted = c.execute(sa.text("select r.attempt, r.n_steps, count(s.id) from rounds r left join steps s "
                                    "on s.round_id = r.id where r.status='aborted' group by r.id")).all()
    eng.dispose()
    assert len(aborted) == 1 and aborted[0][0] == 0 and aborted[0][1] >= 19 and aborted[0][2] == aborted[0][1]
    res = asyncio.run(resume(Bot(srv.base, "recon"), tok))
    assert res.completed, res.error
    with eng.connect() as c:
        tut = c.execute(sa.text("select attempt, status from rounds where kind='tutorial' order by attempt")).all()
    eng.dispose()
    assert [tuple(r) for r in tut] == [(0, "aborted"), (1, "done")]
    with eng.connect() as c:
        positions = {r[0] for r in c.execute(sa.text("select agent_index from rounds"))}
    eng.dispose()
    assert positions == {0}


def test_bad_database_url_is_one_sentence():
    from mesh.study.errors import StudyDBError
    from mesh.study.schema import open_engine

    with pytest.raises(StudyDBError, match="not a database URL"):
        open_engine("definitely not a url")
    with pytest.raises(StudyDBError, match="driver"):
        open_engine("nosuchdb://x/y")
