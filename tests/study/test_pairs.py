"""Human-human rounds through the real server: the lobby pairs first come first served (never a
participant with themself), one tick drives both chefs, every step is stored once, a partner who
leaves ends the round for both, a lobby time-out ends the session with a code."""

from __future__ import annotations

import asyncio
import json

import httpx
import sqlalchemy as sa
import websockets
from study_helpers import ADMIN, resume

from mesh.study.bot import Bot
from mesh.study.runner import ServerProcess

PAIR = {"mode": "human-human", "tutorial": False, "demographics": False, "device_check": False,
        "layouts": ["cramped_room"], "pair_layouts": ["cramped_room", "forced_coordination"], "round_s": 1.0}


def _rows(db_url: str, sql: str) -> list:
    eng = sa.create_engine(db_url)
    with eng.connect() as c:
        out = [dict(r) for r in c.execute(sa.text(sql)).mappings()]
    eng.dispose()
    return out


async def _bots(base: str, pids: list[str], delays: list[float] | None = None, **kw) -> list:
    async def one(pid: str, delay: float):
        await asyncio.sleep(delay)
        return await Bot(base, pid, **kw).run()

    return await asyncio.gather(*(one(p, d) for p, d in zip(pids, delays or [0.0] * len(pids), strict=True)))


def test_two_participants_play_every_pair_round_together(make_server, tmp_path):
    db = f"sqlite:///{tmp_path}/pairs.db"
    srv = make_server(db, **PAIR)
    res = asyncio.run(_bots(srv.base, ["hh-a", "hh-b"], [0.0, 0.3]))
    assert [r.error for r in res] == ["", ""] and all(r.completed for r in res)
    assert [len(r.rounds) for r in res] == [2, 2]
    rounds = _rows(db, "select r.*, p.pid from rounds r join participants p on p.id = r.participant_id "
                       "where r.status = 'done' order by r.id")
    assert len(rounds) == 4 and {r["kind"] for r in rounds} == {"pair"}
    by_id = {r["id"]: r for r in rounds}
    for r in rounds:
        assert r["partner_id"] != r["participant_id"]  # never with themself
        primary = by_id[r["pair_round_id"]]
        if primary["id"] != r["id"]:  # the partner's round of the same game: the other chef
            assert primary["layout"] == r["layout"] and primary["partner_id"] == r["participant_id"]
            assert (primary["agent_index"], r["agent_index"]) == (1, 0)
    steps = _rows(db, "select round_id, count(*) as n, min(t) as t0, max(t) as t1 from steps group by round_id")
    primaries = {r["id"] for r in rounds if r["pair_round_id"] == r["id"]}
    assert {s["round_id"] for s in steps} == primaries  # each game's steps stored once
    assert all(s["n"] == 50 and s["t0"] == 0 and s["t1"] == 49 for s in steps)
    # the two layouts were played, each once per pair
    assert sorted(r["layout"] for r in rounds if r["id"] in primaries) == ["cramped_room", "forced_coordination"]
    prog = httpx.get(srv.base + "/admin/progress.json", headers={"Authorization": f"Bearer {ADMIN}"}).json()
    assert [(p["rounds_done"], p["rounds_total"], p["completed"]) for p in prog["participants"]] == [(2, 2, True)] * 2


def test_lobby_time_out_ends_the_session_with_a_code(make_server, tmp_path):
    db = f"sqlite:///{tmp_path}/alone.db"
    srv = make_server(db, **PAIR, lobby_timeout_s=5.0, completion_code="ALONE-1")
    (res,) = asyncio.run(_bots(srv.base, ["alone"]))
    assert res.error == "" and res.completed and res.code == "ALONE-1" and res.events == ["ended"]
    (p,) = _rows(db, "select ended, completed from participants")
    assert p == {"ended": "lobby_timeout", "completed": 1}


async def _ready(base: str, pid: str) -> str:
    """A new participant through consent and instructions to the first pair stage; their token."""
    async with httpx.AsyncClient(base_url=base, timeout=30) as client:
        r = await client.post("/api/session", json={"pid": pid})
        token = r.json()["token"]
        for kind, answer in (("consent", {"agree": True}), ("instructions", {})):
            st = (await client.get("/api/state", headers={"Authorization": f"Bearer {token}"})).json()
            await client.post("/api/submit", json={"stage_index": st["stage_index"], "kind": kind, "answer": answer},
                              headers={"Authorization": f"Bearer {token}"})
    return token


def _ws(base: str, token: str):
    return websockets.connect(base.replace("http://", "ws://") + "/ws?token=" + token)


async def _until(ws, kind: str, frames: int = 0) -> list[str]:
    """Messages received up to one of type ``kind`` (or up to ``frames`` state frames); their types."""
    seen: list[str] = []
    while True:
        t = json.loads(await asyncio.wait_for(ws.recv(), 60))["type"]
        seen.append(t)
        if t == kind or (frames and seen.count("s") >= frames):
            return seen


async def _leave_mid_round(base: str, pid: str) -> None:
    """A participant who joins, plays a few steps and closes the page."""
    token = await _ready(base, pid)
    async with _ws(base, token) as ws:
        await ws.send('{"type":"join"}')
        await _until(ws, "", frames=10)


def test_partner_leaving_ends_the_round_for_both_and_requeues(make_server, tmp_path):
    db = f"sqlite:///{tmp_path}/leave.db"
    srv = make_server(db, **{**PAIR, "round_s": 3.0})

    async def scenario():
        stay = asyncio.create_task(Bot(srv.base, "stays").run())
        await asyncio.sleep(0.5)
        await _leave_mid_round(srv.base, "leaves")
        await asyncio.sleep(0.5)
        late = asyncio.create_task(Bot(srv.base, "comes-later").run())
        return await asyncio.gather(stay, late)

    stays, late = asyncio.run(scenario())
    assert stays.error == "" and stays.completed and "partner_left" in stays.events
    assert late.completed and late.events == []
    aborted = _rows(db, "select r.status, p.pid, r.n_steps from rounds r join participants p "
                        "on p.id = r.participant_id where r.status = 'aborted' order by p.pid")
    assert [a["pid"] for a in aborted] == ["leaves", "stays"]  # one game, both rounds kept as aborted attempts
    assert all(a["n_steps"] >= 9 for a in aborted), aborted  # the steps played before the partner left
    done = _rows(db, "select p.pid from rounds r join participants p on p.id = r.participant_id "
                     "where r.status = 'done'")
    assert sorted(d["pid"] for d in done) == ["comes-later"] * 2 + ["stays"] * 2


def test_partner_leaving_finishes_the_other_when_configured(make_server, tmp_path):
    db = f"sqlite:///{tmp_path}/finish.db"
    srv = make_server(db, **{**PAIR, "round_s": 3.0}, partner_left="finish")

    async def scenario():
        stay = asyncio.create_task(Bot(srv.base, "stays").run())
        await asyncio.sleep(0.5)
        await _leave_mid_round(srv.base, "leaves")
        return await stay

    stays = asyncio.run(scenario())
    assert stays.completed and stays.events[0] == "partner_left" and stays.rounds == []
    ended = _rows(db, "select pid, ended from participants order by pid")
    assert ended == [{"pid": "leaves", "ended": ""}, {"pid": "stays", "ended": "partner_left"}]


def test_second_tab_never_pairs_with_itself_and_ends_the_round_for_the_partner(make_server, tmp_path):
    srv = make_server(f"sqlite:///{tmp_path}/tabs.db", **{**PAIR, "round_s": 2.0})

    async def scenario():
        ta, tb = await _ready(srv.base, "tab-a"), await _ready(srv.base, "tab-b")
        async with _ws(srv.base, ta) as a1:
            await a1.send('{"type":"join"}')
            assert await _until(a1, "lobby") == ["lobby"]
            async with _ws(srv.base, ta) as a2:  # the same participant in a second tab joins too
                assert (await _until(a1, "replaced"))[-1] == "replaced"
                await a2.send('{"type":"join"}')
                assert await _until(a2, "lobby") == ["lobby"]  # alone in the lobby: not paired with themself
                async with _ws(srv.base, tb) as b:
                    await b.send('{"type":"join"}')
                    assert (await _until(b, "round"))[-1] == "round" and (await _until(a2, "round"))[-1] == "round"
                    await _until(b, "", frames=10)
                    async with _ws(srv.base, ta) as a3:  # a third tab mid-round: the round ends for both
                        left = await _until(b, "partner_left")
                        assert left[-1] == "partner_left" and (await _until(b, "lobby"))[-1] == "lobby"  # re-queued
                        assert (await _until(a2, "replaced"))[-1] == "replaced"
                        await a3.send('{"type":"join"}')
                        assert (await _until(a3, "round"))[-1] == "round"
                        return await _until(a3, "done"), await _until(b, "done")

    done_a, done_b = asyncio.run(scenario())
    assert done_a[-1] == done_b[-1] == "done"
    rounds = _rows(srv.db_url, "select p.pid, r.status from rounds r join participants p on p.id = r.participant_id "
                               "order by r.id")
    # the first game (tab-a waited first: chef 0) aborted; in the second tab-b, re-queued, waited first
    assert [(r["pid"], r["status"]) for r in rounds] == [("tab-a", "aborted"), ("tab-b", "aborted"),
                                                         ("tab-b", "done"), ("tab-a", "done")]


def test_sigkill_mid_pair_round_keeps_the_steps_and_both_go_on(make_server, tmp_path):
    db = f"sqlite:///{tmp_path}/kill.db"
    cfg = {**PAIR, "round_s": 3.0, "flush_s": 0.2}
    srv = make_server(db, **cfg)

    async def mid_round():
        ta, tb = await _ready(srv.base, "kill-a"), await _ready(srv.base, "kill-b")
        async with _ws(srv.base, ta) as a, _ws(srv.base, tb) as b:
            await a.send('{"type":"join"}')
            await _until(a, "lobby")
            await b.send('{"type":"join"}')
            await _until(a, "", frames=80)
            srv.kill()
        return ta, tb

    ta, tb = asyncio.run(mid_round())
    from study_helpers import FAST

    srv2 = ServerProcess(db, admin_token=ADMIN, **{**FAST, **cfg}).start()
    try:
        rounds = _rows(db, "select r.id, r.status, r.pair_round_id, count(s.id) as kept from rounds r left join "
                           "steps s on s.round_id = r.id group by r.id order by r.id")
        assert [r["status"] for r in rounds] == ["aborted", "aborted"]
        primary, partner = rounds
        assert partner["kept"] == 0 and 80 - 50 - 10 <= primary["kept"] <= 80  # at most the last second is lost

        async def both():
            return await asyncio.gather(resume(Bot(srv2.base, "kill-a"), ta), resume(Bot(srv2.base, "kill-b"), tb))

        res = asyncio.run(both())
        assert all(r.completed and not r.error for r in res) and [len(r.rounds) for r in res] == [2, 2]
    finally:
        srv2.stop()


def test_mixed_study_human_agent_rounds_then_a_human_human_block(make_server, tmp_path):
    from mesh.study.export import load_pair_rounds, load_tidy, open_engine, round_trials

    db = f"sqlite:///{tmp_path}/mixed.db"
    srv = make_server(db, **{**PAIR, "mode": "mixed", "pair_layouts": ["forced_coordination"], "pair_block": "last"})
    res = asyncio.run(_bots(srv.base, ["mx-a", "mx-b"], label_agents={"A": "greedy", "B": "random"}))
    assert all(r.completed and not r.error for r in res)
    assert [[(x["kind"], x["layout"]) for x in r.rounds] for r in res] == [
        [("round", "cramped_room"), ("round", "cramped_room"), ("pair", "forced_coordination")]] * 2
    tidy = load_tidy(db)
    assert len(tidy["rounds"]) == 4 and set(tidy["rounds"]["agent"]) == {"greedy", "random"}  # the agent analysis
    pairs = load_pair_rounds(db)
    assert sorted(pairs["participant"]) == ["mx-a", "mx-b"]
    assert set(pairs["partner"]) == {"mx-a", "mx-b"} and len(set(pairs["trial_id"])) == 1
    eng = open_engine(db)
    trials = round_trials(eng)
    eng.dispose()
    assert sorted(t.trial_id.split("-")[1] for t in trials) == ["pair"] + ["study"] * 4


def test_study_import_errors_are_one_sentence(tmp_path, monkeypatch, capsys):
    import pytest

    from mesh.cli import main

    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    (tmp_path / "cache" / "datasets" / "lab").mkdir(parents=True)
    (tmp_path / "x.db").touch()  # a database file that is there (none.db is not)
    cases = [  # (arguments, status: 2 for a usage error, 1 for another, what the line says)
        (["--study", f"sqlite:///{tmp_path}/none.db", "--name", "other"], 2, "does not exist"),
        (["--study", f"sqlite:///{tmp_path}/x.db", "--name", "9lab"], 1, "must start with a letter"),
        (["--study", f"sqlite:///{tmp_path}/x.db", "--name", "lab"], 1, "exists already"),
        (["--study", f"sqlite:///{tmp_path}/x.db", "--test-share", "1.5"], 2, "--test-share"),
        (["--name", "lab"], 2, "--name goes with --study"),
    ]
    for args, status, text in cases:
        with pytest.raises(SystemExit) as exc:
            main(["data", "import", *args])
        err = capsys.readouterr().err.strip()
        assert exc.value.code == status and text in err and "Traceback" not in err and len(err.splitlines()) == 1, err
    with pytest.raises(SystemExit) as exc:
        main(["data", "verify", "--layout", "nowhere_kitchen"])
    assert exc.value.code == 2 and "unknown layout 'nowhere_kitchen'" in capsys.readouterr().err


def test_pair_games_stored_and_replayed_on_sqlite_and_postgresql(make_server, db_url):
    from mesh.data.replay import replay_trial
    from mesh.study.export import open_engine, round_trials

    srv = make_server(db_url, **PAIR)
    res = asyncio.run(_bots(srv.base, ["pg-a", "pg-b"]))
    assert all(r.completed and not r.error for r in res)
    srv.stop()
    eng = open_engine(db_url)
    trials = round_trials(eng)
    with eng.connect() as c:
        partners = sorted(tuple(r) for r in c.execute(sa.text(
            "select participant_id, partner_id from rounds where kind = 'pair' and status = 'done'")))
    eng.dispose()
    assert len(trials) == 2 and all(t.n_steps == 50 for t in trials)
    assert all(replay_trial(t).state_match.all() and replay_trial(t).reward_match.all() for t in trials)
    assert partners == [(1, 2), (1, 2), (2, 1), (2, 1)]


def test_a_pair_plays_each_pair_layout_once_whoever_waits_first():
    from mesh.study.config import load_config
    from mesh.study.design import plan_for
    from mesh.study.lobby import pair_layout

    cfg = load_config(None, **{**PAIR, "pair_layouts": ["cramped_room", "forced_coordination", "counter_circuit"]})
    plans = [plan_for(cfg, slot) for slot in (0, 1)]
    pair_stages = [[s for s in p if s["kind"] == "pair"] for p in plans]
    assert [s["layout"] for s in pair_stages[0]] != [s["layout"] for s in pair_stages[1]]  # different orders
    for firsts in ([0, 0, 0], [0, 1, 0], [1, 0, 1], [1, 1, 0]):  # who of the two waited first, round by round
        played: list[set[str]] = [set(), set()]
        for k, who in enumerate(firsts):
            lay = pair_layout(plans[who], pair_stages[who][k], played[who], played[1 - who])
            played[0].add(lay)
            played[1].add(lay)
        assert played[0] == set(cfg.pair_layouts), firsts
    # a new partner who played the first waiter's next layout already: the one neither has played
    lay = pair_layout(plans[0], pair_stages[0][1], {pair_stages[0][0]["layout"]}, {pair_stages[0][1]["layout"]})
    assert lay == pair_stages[0][2]["layout"]
