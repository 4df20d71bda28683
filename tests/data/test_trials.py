"""The 2019 trials: import, exact replay, subtasks, the store's atomicity and the CLI contracts."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mesh.data import load_trials
from mesh.data.replay import chained_replay_matches, verify
from mesh.data.subtasks import SUBTASKS, subtask_counts, trial_subtasks
from mesh.data.trials import read_store, save_store
from mesh.errors import DataError


@pytest.fixture(scope="session")
def trials():
    return load_trials()


def test_76_trials_with_the_published_split_sizes(trials):
    assert len(trials) == 76
    per = {}
    for t in trials:
        per.setdefault((t.layout, t.split), 0)
        per[(t.layout, t.split)] += 1
    assert per[("asymmetric_advantages", "train")] == 9 and per[("asymmetric_advantages", "test")] == 8
    assert per[("forced_coordination", "train")] == 6 and per[("counter_circuit", "test")] == 7
    assert sum(t.n_steps for t in trials if t.split == "train") == 46729
    assert sum(t.n_steps for t in trials if t.split == "test") == 44373
    assert min(t.n_steps for t in trials) == 1132 and max(t.n_steps for t in trials) == 1204


def test_every_recorded_transition_replays_exactly(trials):
    out = verify(trials)
    assert out["trials"] == 76
    assert out["matched"] == out["reward_matched"] == out["transitions"] == 91102
    assert out["serve_count_matches_score"] == 76
    assert out["failures"] == []


def test_chained_replay_from_the_start_state_alone(trials):
    # The engine alone, fed only the start state and the actions, walks through every recorded state.
    for tr in trials[::15]:
        assert chained_replay_matches(tr)


def test_newer_rules_do_not_replay_the_2019_data(trials):
    # A sanity check that replay is sensitive to the rules: newer rules fail at soup starts.
    from mesh.data.replay import replay_trial
    from mesh.env import Engine

    tr = trials[0]
    rep = replay_trial(tr, Engine(tr.layout_obj, rules="new"))
    assert 0.5 < rep.state_match.mean() < 0.99


def test_subtasks_follow_events_and_count_serves(trials):
    tr = next(t for t in trials if t.layout == "cramped_room")
    df = trial_subtasks(tr)
    assert set(df["subtask"]) <= set(SUBTASKS)
    counts = subtask_counts(df)
    assert sum(counts["serve_soup"]) * 5 == tr.score
    # ξ order: by step, player 0 before player 1 within a step
    keys = list(zip(df["t"], df["player"], strict=True))
    assert keys == sorted(keys)
    # every onion put down was picked up first (per player, running balance never negative)
    for p in (0, 1):
        seq = df[df["player"] == p]["subtask"].tolist()
        bal = 0
        for s in seq:
            bal += {"pickup_onion": 1, "place_onion": -1}.get(s, 0)
            assert 0 <= bal <= 1


def test_store_round_trip_and_corruption(tmp_path, trials):
    path = tmp_path / "store.npz"
    save_store(trials[:3], path)
    back = read_store(path)
    assert [t.trial_id for t in back] == [t.trial_id for t in trials[:3]]
    assert back[1].states.equals(trials[1].states) and np.array_equal(back[1].actions, trials[1].actions)
    assert not [p for p in tmp_path.iterdir() if p.name != "store.npz"], "temporary files left behind"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match="corrupted"):
        read_store(path)


def test_failed_write_keeps_the_old_store(tmp_path, trials, monkeypatch):
    path = tmp_path / "store.npz"
    save_store(trials[:2], path)
    before = path.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(OSError):
        save_store(trials[:3], path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["store.npz"]


def _mesh(*args, env=None):
    return subprocess.run([sys.executable, "-m", "mesh.cli.__main__", *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})})


def test_cli_verify_and_subtasks_json(trials):
    out = _mesh("data", "verify", "--json")
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert res["matched"] == res["transitions"] == res["reward_matched"] == 91102
    out = _mesh("data", "subtasks", "--json")
    rows = json.loads(out.stdout)
    assert len(rows) == 76
    row = rows[0]
    assert set(row) >= {"layout", "trial_id", "split", "score", "counts"}
    assert set(row["counts"]) == set(SUBTASKS) and all(len(v) == 2 for v in row["counts"].values())
    assert all(sum(r["counts"]["serve_soup"]) * 5 == r["score"] for r in rows)


def test_cli_errors_are_one_sentence_without_traceback(tmp_path, trials):
    out = _mesh("data", "show", "no-such-trial")
    assert out.returncode == 2 and "Traceback" not in out.stderr and "no trial 'no-such-trial'" in out.stderr  # usage
    out = _mesh("data", "list", "--layout", "nowhere")
    assert out.returncode == 2 and "Traceback" not in out.stderr and "unknown layout" in out.stderr
    # a corrupted source pickle, with no cache to fall back on
    bad = tmp_path / "src"
    bad.mkdir()
    (bad / "clean_train_trials.pickle").write_bytes(b"not a pickle")
    (bad / "clean_test_trials.pickle").write_bytes(b"not a pickle")
    out = _mesh("data", "import", env={"MESH_OVERCOOKED_DATA": str(bad), "MESH_CACHE": str(tmp_path / "c")})
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert "clean_train_trials.pickle' is missing or corrupted" in out.stderr
    assert not list((tmp_path / "c").glob("*.npz")), "a half-written store was left"
    out = _mesh("data", "import", env={"MESH_OVERCOOKED_DATA": str(tmp_path / "none"), "MESH_CACHE": str(tmp_path)})
    assert out.returncode == 1 and "does not hold both" in out.stderr


def test_corrupted_cache_is_rebuilt(tmp_path, trials, monkeypatch):
    from mesh.data import trials as trials_mod

    path = tmp_path / "trials-v1.npz"
    path.write_bytes(b"garbage")
    monkeypatch.setattr(trials_mod, "_store_path", lambda: path)
    calls = []
    monkeypatch.setattr(trials_mod, "import_pickles", lambda folder, progress=None: calls.append(1) or trials[:2])
    got = trials_mod.load_trials()
    assert calls == [1] and len(got) == 2 and len(read_store(path)) == 2
