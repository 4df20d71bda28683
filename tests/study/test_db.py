"""The study database on SQLite and on a real PostgreSQL server: every Store operation, and one full
simulated participant through the real server, exported and replayed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import sqlalchemy as sa
from study_helpers import assert_trials_replay, counts, run_bot

from mesh.study.config import load_config
from mesh.study.db import Conflict, Refused, Store
from mesh.study.design import condition_for, condition_order, plan_for
from mesh.study.export import export, load_tidy
from mesh.study.schema import SCHEMA_VERSION, open_engine, participants, rounds, steps


def _row(rid: int, t: int) -> dict:
    return {"round_id": rid, "t": t, "state": "{}", "a0": 4, "a1": 2, "e0": 0, "e1": 0, "reward": 0.0, "keys": "[]",
            "beliefs": None, "server_ts": 1.0 + t, "lateness_ms": 0.5}


def test_store_operations(db_url):
    cfg = load_config()
    st = Store(db_url)
    try:
        def new(pid: str) -> dict:
            return st.create_participant(pid, "tok-" + pid, lambda n: plan_for(cfg, n), condition_order,
                                         lambda: "CODE", lambda n: condition_for(cfg, n), study_id="S", session_id="X")

        a, b = new("pa"), new("pb")
        assert (a["number"], b["number"]) == (0, 1) and json.loads(a["condition"])["slot"] == 0
        assert st.participant(token="tok-pa")["id"] == a["id"] and st.participant(token="nope") is None
        assert st.submit_answer(a["id"], 0, "consent", {"agree": True}) == (1, False)
        assert st.submit_answer(a["id"], 0, "consent", {"agree": True}) == (1, True)  # idempotent
        with pytest.raises(Conflict):
            st.submit_answer(a["id"], 5, "likert", {})
        values = {"kind": "round", "layout": "cramped_room", "agent": "greedy", "label": "A", "agent_index": 1,
                  "round_index": 0, "layout_position": 0, "step_ms": 150.0, "run_id": None, "agent_hash": "h"}
        r1 = st.start_round(a["id"], 7, values)
        st.insert_steps([_row(r1, t) for t in range(3)])
        r2 = st.start_round(a["id"], 7, values)  # the first attempt is aborted, its steps kept
        st.abort_round(r2, [_row(r2, 0)], {"n_steps": 1})
        r3 = st.start_round(a["id"], 7, values)
        result = {"n_steps": 2, "soups": 1, "key_presses": 12, "flagged": False, "final_state": "{}",
                  "focus_losses": 1, "focus_events": "[]", "human_idle_s": 0.0, "robot_idle_s": 0.0,
                  "concurrent_s": 0.0, "functional_delay_s": 0.0}
        st.finish_round(r3, a["id"], 7, [_row(r3, 0), _row(r3, 1)], result)
        with pytest.raises(Conflict):
            st.start_round(a["id"], 7, values)
        with st.engine.connect() as c:
            got = c.execute(sa.select(rounds.c.attempt, rounds.c.status).order_by(rounds.c.id)).all()
            per = dict(c.execute(sa.select(steps.c.round_id, sa.func.count()).group_by(steps.c.round_id)).all())
        assert [tuple(g) for g in got] == [(0, "aborted"), (1, "aborted"), (2, "done")]
        assert per == {r1: 3, r2: 1, r3: 2}
        r4 = st.start_round(b["id"], 7, values)
        assert st.recover() == 1  # after a crash the running attempt is aborted, its steps kept
        st.insert_steps([_row(r4, 0)])
        assert st.unlock("pb") and st.participant(pid="pb")["token_hash"] == ""
        assert st.reset("pa") and st.participant(pid="pa") is None
        prog = st.progress()
        assert prog["n_participants"] == 2 and prog["rounds_done"] == 1 and prog["steps"] == 7
        assert new("pa")["number"] == 0  # the reset participant's slot was freed
        run = st.record_run("1.0", {"x": 1}, {"greedy@cramped_room": "builtin"})
        assert run >= 1
    finally:
        st.close()
    eng = open_engine(db_url)
    with eng.connect() as c:
        assert c.execute(sa.text("select value from schema_info")).scalar_one() == str(SCHEMA_VERSION)
    eng.dispose()


def test_one_full_simulated_participant(db_url, make_server, tmp_path):
    srv = make_server(db_url)
    res = run_bot(srv.base, "full-1")
    assert res.completed, res.error
    srv.stop()
    c = counts(db_url)
    assert c["participants"] == 1 and c["rounds_done"] == 4 and c["tutorials_done"] == 1
    assert all(n == k for n, k in c["steps_per_done_round"]) and c["running_steps"] == 0
    tidy = load_tidy(db_url)
    assert len(tidy["rounds"]) == 4 and tidy["rounds"][["q1", "q2", "q3", "q4"]].notna().all().all()
    assert len(tidy["preferences"]) == 2 and tidy["participants"]["gender"].notna().all()
    out = export(db_url, tmp_path / "out")
    assert out["trials"] == 4 and out["configs"] == 1
    assert_trials_replay(tmp_path / "out" / "trials.npz")  # the stored steps replay exactly


def test_a_long_layout_path_and_label_play(db_url, make_server, tmp_path):
    """What the config names is stored without a length limit: a 93-character layout path and a
    17-character label (over the old String(64) and String(16) columns, which PostgreSQL enforced)
    play to the end on both databases, and the export keeps them whole."""
    from importlib import resources

    text = (resources.files("mesh.env") / "layouts" / "cramped_room.layout").read_text()
    stem = str(tmp_path / "layouts") + "/"
    path = stem + "l" * (93 - len(stem) - len(".layout")) + ".layout"
    assert len(path) == 93
    Path(path).parent.mkdir()
    Path(path).write_text(text)
    label = "Partner-label-017"
    assert len(label) == 17
    srv = make_server(db_url, layouts=[path], labels=[label, "B"])
    res = run_bot(srv.base, "long-1", label_agents={label: "greedy", "B": "random"})
    assert res.completed, res.error
    srv.stop()
    tidy = load_tidy(db_url)
    assert set(tidy["rounds"]["layout"]) == {path} and set(tidy["rounds"]["label"]) == {label, "B"}
    assert counts(db_url)["rounds_done"] == 2


def test_an_old_databases_length_limits_are_lifted(postgres_url):
    """A PostgreSQL database written when rounds.layout was varchar(64) gets text columns when opened."""
    eng = open_engine(postgres_url)
    with eng.begin() as c:
        c.exec_driver_sql("ALTER TABLE rounds ALTER COLUMN layout TYPE VARCHAR(64)")
        c.exec_driver_sql("ALTER TABLE rounds ALTER COLUMN label TYPE VARCHAR(16)")
    eng.dispose()
    eng = open_engine(postgres_url)
    cols = {c["name"]: c["type"] for c in sa.inspect(eng).get_columns("rounds")}
    eng.dispose()
    assert getattr(cols["layout"], "length", None) is None and getattr(cols["label"], "length", None) is None


def test_a_completion_the_key_press_rule_flags_frees_its_slot(db_url):
    """A participant who completes with a flagged round (too few key presses) gives their slot back,
    so the next newcomer refills it; an unflagged completion keeps its slot, and a flagged one does
    not take its slot back when seen again."""
    plan = [{"kind": "round"}, {"kind": "done"}]
    st = Store(db_url)
    try:
        def new(pid: str) -> dict:
            return st.create_participant(pid, "tok-" + pid, lambda n: plan, lambda p: "x", lambda: "CODE",
                                         lambda n: {"slot": n})

        values = {"kind": "round", "layout": "cramped_room", "agent": "greedy", "label": "A", "agent_index": 1,
                  "round_index": 0, "layout_position": 0, "step_ms": 150.0, "run_id": None, "agent_hash": "h"}
        a, b = new("fa"), new("fb")
        for p, flagged in ((a, True), (b, False)):
            rid = st.start_round(p["id"], 0, values)
            st.finish_round(rid, p["id"], 0, [], {"n_steps": 1, "soups": 0, "key_presses": 2, "flagged": flagged})
        assert st.participant(pid="fa")["completed"] and st.participant(pid="fa")["slot_released"]
        assert not st.participant(pid="fb")["slot_released"]
        st.touch(a["id"])
        assert st.participant(pid="fa")["slot_released"]
        assert new("fc")["number"] == a["number"] == 0  # refilled
    finally:
        st.close()


def test_a_slot_is_held_briefly_before_consent_and_for_good_after(db_url):
    """A session that never gives consent holds its slot for ``hold_s`` only (and never counts for
    the cap); one that gives consent after losing its slot gets the lowest free slot and its plan."""
    cfg = load_config()
    now = [1000.0]

    class Clock:
        def now(self, pk=None):  # noqa: ANN001, ANN202
            return now[0]

    st = Store(db_url, clock=Clock())
    try:
        def new(pid: str) -> dict:
            return st.create_participant(pid, "tok-" + pid, lambda n: plan_for(cfg, n), condition_order,
                                         lambda: "CODE", lambda n: condition_for(cfg, n), timeout_s=1800.0,
                                         cap=1, hold_s=300.0)

        a = new("ha")
        assert new("hb")["number"] == 1  # the cap (1) counts only participants past consent
        now[0] += 301.0  # both silent past the short hold
        c = new("hc")
        assert c["number"] == 0 and st.participant(pid="ha")["slot_released"]
        slot = st.confirm_slot(a["id"], lambda n: plan_for(cfg, n), condition_order, lambda n: condition_for(cfg, n),
                               cap=1)
        assert slot == 1 and not st.participant(pid="ha")["slot_released"]  # hb's slot went back too
        assert json.loads(st.participant(pid="ha")["condition"])["slot"] == 1
        with st.engine.begin() as conn:
            conn.execute(sa.update(participants).where(participants.c.id == a["id"]).values(stage=1))
        with pytest.raises(Refused):  # one participant past consent: the cap is reached
            st.confirm_slot(c["id"], lambda n: plan_for(cfg, n), condition_order, lambda n: condition_for(cfg, n),
                            cap=1)
    finally:
        st.close()

