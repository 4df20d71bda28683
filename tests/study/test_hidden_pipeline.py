"""A study on a hidden-order kitchen end to end: simulated participants play signal_split with each
other and with the testbed's cooks (`mesh study simulate`), `mesh data import --study` keeps every
step's order and its seer, `mesh data verify` replays states, orders and rewards by order, and
`mesh data subtasks` annotates the tomato soups; a trial whose recorded order or reward is changed
no longer verifies."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
from typer.testing import CliRunner

from mesh.cli import app
from mesh.data.replay import replay_trial, verify
from mesh.data.subtasks import TOMATO_SUBTASKS
from mesh.data.trials import load_trials
from mesh.env.events import EV_SERVE_SOUP
from mesh.study.runner import dump_toml

STUDY = {"mode": "mixed", "layouts": ["signal_split"], "pair_layouts": ["signal_split"],
         "agents": ["signal-cook:adaptive", "signal-cook:coin"], "labels": ["A", "B"], "tutorial": False,
         "round_s": 15.0}


def _run(*args: str) -> dict | list:
    res = CliRunner().invoke(app, list(args))
    assert res.exit_code == 0, (args, res.output, res.exception)
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_a_hidden_order_study_imports_replays_by_order_and_annotates(tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    config = tmp_path / "study.toml"
    config.write_text(dump_toml(STUDY), encoding="utf-8")
    db = f"sqlite:///{tmp_path}/hid.db"
    sim = _run("study", "simulate", "--config", str(config), "--participants", "2", "--concurrency", "2",
               "--db", db, "--seed", "4", "--json")
    assert sim["completed"] == 2 and sim["rounds"] == 6  # one pair game (a round each) and 2 x 2 with cooks

    imp = _run("data", "import", "--study", db, "--name", "hid", "--rounds", "all", "--json")
    assert imp["trials"] == 5 and imp["layouts"] == {"hid_signal_split": 5}
    trials = load_trials(layouts=["hid_signal_split"])
    assert all(t.has_orders and t.order_seer == 1 and t.order_kinds == ("onion", "tomato") for t in trials)
    assert all(t.orders.shape == (t.n_steps,) and set(t.orders.tolist()) <= {0, 1} for t in trials)
    assert sum("-pair-" in t.trial_id for t in trials) == 1
    assert sum(t.soups for t in trials) > 0  # soups that were the order (5 points each, as in 2019)

    ver = _run("data", "verify", "--layout", "hid_signal_split", "--json")
    assert ver["trials"] == 5 and ver["failures"] == []
    assert ver["matched"] == ver["reward_matched"] == ver["transitions"] == ver["order_steps"] == ver["order_matched"]
    assert ver["serve_count_matches_score"] == 5

    sub = _run("data", "subtasks", "--layout", "hid_signal_split", "--json")
    assert len(sub) == 5 and all(set(TOMATO_SUBTASKS) <= set(r["counts"]) for r in sub)
    served = sum(r["counts"]["serve_soup"][1] + r["counts"]["serve_tomato_soup"][1] for r in sub)
    assert served == sum(int((replay_serves(t)).sum()) for t in trials) > 0

    t = next(t for t in trials if (replay_serves(t) > 0).any())
    step = int(np.flatnonzero(replay_serves(t))[0])
    flipped = t.orders.copy()
    flipped[step] = 1 - flipped[step]  # the order the soup was judged by, recorded wrong
    paid = t.recorded_reward.copy()
    paid[step] = 5.0 - paid[step]  # a soup recorded as paid that did not (or the other way round)
    for bad in (replace(t, orders=flipped), replace(t, recorded_reward=paid)):
        res = verify([bad])
        assert res["failures"] and res["failures"][0]["first_mismatch_step"] <= step


def replay_serves(trial) -> np.ndarray:
    """(T,) soups served at each step of the replay."""
    return (replay_trial(trial).result.events.code == EV_SERVE_SOUP).sum(axis=1)
