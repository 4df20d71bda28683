import json
import subprocess
import sys
from collections import Counter

import pytest

from mesh.study.config import load_config
from mesh.study.design import (
    CELL_FAMILIES,
    balance_counts,
    balanced_latin_square,
    block_size,
    condition_for,
    condition_order,
    is_balanced,
    nearest_balanced,
    plan_for,
)
from mesh.study.errors import StudyConfigError


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_latin_square_is_balanced(n):
    rows = balanced_latin_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for row in rows:
        assert sorted(row) == list(range(n))
    for pos in range(n):  # every treatment equally often at every position
        assert len(set(Counter(r[pos] for r in rows).values())) == 1
    pairs = Counter((r[i], r[i + 1]) for r in rows for i in range(n - 1))
    assert len(pairs) == n * (n - 1) and len(set(pairs.values())) == 1  # first-order carry-over balanced


def test_plan_follows_the_study_design():
    cfg = load_config()
    plan = plan_for(cfg, 0)
    kinds = [s["kind"] for s in plan]
    assert kinds[:5] == ["consent", "demographics", "instructions", "check", "tutorial"] and kinds[-1] == "done"
    assert kinds.count("round") == 10 and kinds.count("likert") == 10 and kinds.count("preference") == 5
    for i, s in enumerate(plan):
        if s["kind"] == "round":
            assert plan[i + 1]["kind"] == "likert" and plan[i + 1]["round_index"] == s["round_index"]
            assert plan[i + 1]["label"] == s["label"]
    rounds = [s for s in plan if s["kind"] == "round"]
    assert [r["round_index"] for r in rounds] == list(range(10))
    assert [r["layout_position"] for r in rounds] == [k // 2 for k in range(10)]
    for k in range(0, 10, 2):  # both agents per layout, back to back, under distinct labels
        assert rounds[k]["layout"] == rounds[k + 1]["layout"]
        assert {rounds[k]["agent"], rounds[k + 1]["agent"]} == set(cfg.agents)
        assert {rounds[k]["label"], rounds[k + 1]["label"]} == set(cfg.labels)
    # One participant's agent order alternates between layouts (no participant always meets MESH first).
    assert [rounds[k]["agent"] for k in range(0, 10, 2)] == ["mesh", "baseline"] * 2 + ["mesh"]


@pytest.mark.parametrize("overrides", [
    {},  # the paper's design: 5 layouts (10 Latin rows) x 2 agent orders x 2 label orders = 40
    {"counterbalance_agent_index": True, "layouts": ["cramped_room", "coordination_ring", "forced_coordination",
                                                     "counter_circuit"],
     "agents": ["greedy", "random", "stay"], "labels": ["A", "B", "C"]},
])
def test_one_block_balances_every_cell_and_two_slots_balance_agent_order(overrides):
    cfg = load_config(None, **overrides)
    n = block_size(cfg)
    assert n == len(balanced_latin_square(len(cfg.layouts))) * len(cfg.agents) ** 2 * (
        2 if cfg.counterbalance_agent_index else 1)
    counts = balance_counts(cfg, [plan_for(cfg, k) for k in range(n)])
    assert is_balanced(counts) == {f: True for f in CELL_FAMILIES}, counts
    assert all(v > 0 for cells in counts.values() for v in cells.values())
    # A block less one participant is not balanced (the check can fail).
    assert not all(is_balanced(balance_counts(cfg, [plan_for(cfg, k) for k in range(n - 1)])).values())
    # The agent rotation varies fastest: consecutive slots already balance who comes first.
    k = len(cfg.agents)
    pair = balance_counts(cfg, [plan_for(cfg, s) for s in range(k)])
    assert is_balanced(pair)["first_in_layout"] and is_balanced(pair)["round_agent"]
    assert condition_for(cfg, n)["block"] == 1 and condition_for(cfg, n)["latin_row"] == 0


def test_plan_cli_120_participants_is_exactly_balanced():
    r = subprocess.run([sys.executable, "-m", "mesh.cli", "study", "plan", "--participants", "120", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads(r.stdout)
    assert rep["block_size"] == 40 and rep["complete_blocks"] == 3
    assert rep["balanced"] == {f: True for f in CELL_FAMILIES}
    assert set(rep["counts"]["first_in_layout"].values()) == {60}  # 120 x 5 layouts / 10 cells
    assert set(rep["counts"]["round_agent"].values()) == {60}
    assert set(rep["counts"]["layout_position"].values()) == {24}
    assert len(rep["plans"]) == 120
    r0 = rep["plans"][0]["rounds"][0]
    assert set(r0) == {"layout", "agent", "label", "round_index", "layout_position", "agent_index"}


@pytest.mark.parametrize(("overrides", "n", "expect"), [
    ({}, 24, (None, 40)), ({}, 125, (120, 160)), ({}, 120, (120, 120)),
    ({"counterbalance_agent_index": True}, 120, (80, 160)), ({"counterbalance_agent_index": True}, 24, (None, 80)),
    ({"layouts": ["cramped_room", "forced_coordination"]}, 13, (8, 16)),
])
def test_the_nearest_balanced_sizes_are_balanced_and_nothing_between_is(overrides, n, expect):
    cfg = load_config(None, **overrides)
    below, above = nearest_balanced(cfg, n)
    assert (below, above) == expect

    def balanced(m: int) -> bool:
        return all(is_balanced(balance_counts(cfg, [plan_for(cfg, k) for k in range(m)])).values())

    for m in (below, above):
        assert m is None or balanced(m)
    assert not any(balanced(m) for m in range((below or 0) + 1, above) if m != n) and balanced(n) == (below == n)


def test_plan_cli_names_the_nearest_balanced_sizes(tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text("counterbalance_agent_index = true\n")
    r = subprocess.run([sys.executable, "-m", "mesh.cli", "study", "plan", "--participants", "120", "--config",
                        str(cfg)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "the nearest balanced sizes are 80 and 160 (blocks of 80)" in r.stdout
    r = subprocess.run([sys.executable, "-m", "mesh.cli", "study", "plan", "--participants", "24"],
                       capture_output=True, text=True, timeout=120)
    assert "24 participants cannot be balanced" in r.stdout and "nearest balanced size is 40" in r.stdout


def test_125_completions_with_random_dropouts_fill_slots_0_to_124(db_url, monkeypatch):
    """Arrivals every minute, 20-minute sessions, a quarter abandon midway; abandoned slots return
    after slot_timeout (30 min) and the cap (125) stops new starts. The completed participants then
    hold exactly slots 0..124: the first three blocks exactly balanced, whatever the drop-outs."""
    import time

    import numpy as np
    import sqlalchemy as sa

    from mesh.study.db import Refused, Store, participants

    clock = [1_000_000.0]
    monkeypatch.setattr(time, "time", lambda: clock[0])
    cfg = load_config()
    store = Store(db_url)
    rng = np.random.default_rng(7)
    pending: list[tuple[float, int]] = []  # (completion time, participant id)
    refused = dropped = arrivals = 0
    try:
        while True:
            clock[0] += 60.0
            for t, pk in [e for e in pending if e[0] <= clock[0]]:
                pending.remove((t, pk))
                store.touch(pk)
                with store.engine.begin() as c:
                    c.execute(participants.update().where(participants.c.id == pk).values(completed=True))
            with store.engine.connect() as c:
                done = c.execute(sa.select(sa.func.count()).where(participants.c.completed.is_(True))).scalar_one()
            if done >= 125:
                break
            arrivals += 1
            try:
                p = store.create_participant(f"p{arrivals}", f"tok{arrivals}", lambda n: plan_for(cfg, n),
                                             condition_order, lambda: "CODE", lambda n: condition_for(cfg, n),
                                             timeout_s=30 * 60.0, cap=125)
            except Refused:
                refused += 1
                continue
            with store.engine.begin() as c:  # they give consent at once (the cap counts consented participants)
                c.execute(participants.update().where(participants.c.id == p["id"]).values(stage=1))
            if rng.random() < 0.25:
                dropped += 1  # never seen again
            else:
                pending.append((clock[0] + 20 * 60.0, p["id"]))
        with store.engine.connect() as c:
            rows = c.execute(sa.select(participants.c.number, participants.c.plan, participants.c.completed)).all()
    finally:
        store.close()
    assert dropped > 20 and refused > 0
    completed = sorted((int(r.number), json.loads(r.plan)) for r in rows if r.completed)
    assert [n for n, _ in completed] == list(range(125))
    counts = balance_counts(cfg, [p for n, p in completed if n < 120])
    assert is_balanced(counts) == {f: True for f in CELL_FAMILIES}
    # Abandoned participants' slots were handed out again.
    assert len({int(r.number) for r in rows}) < len(rows)


def test_config_errors_are_one_sentence(tmp_path):
    bad = tmp_path / "s.toml"
    cases = {
        'nonsense = 1': "unknown setting 'nonsense'",
        'step_ms = "fast"': "wrong type",
        'agents = ["greedy", "nobody"]\nlabels = ["A", "B"]': "unknown agent 'nobody'",
        'layouts = ["moon_base"]': "unknown layout",
        'agent_index = 2': "agent_index",
        'labels = ["A"]': "labels",
        'this is not toml': "not valid TOML",
    }
    for text, msg in cases.items():
        bad.write_text(text)
        with pytest.raises(StudyConfigError, match=msg):
            load_config(bad)
    cfg = load_config(None, step_ms=50.0, round_s=2.0)
    assert cfg.round_steps == 40
