"""The export is typed, the same in CSV and Parquet: ages, Likert answers, counts and indices are
integers (``34``, never ``34.0``, missing values empty), and moments are ISO-8601 UTC strings, on a
real small database filled by the simulator (`mesh study simulate`); ``load_tidy`` gives the
analysis the same values."""

from __future__ import annotations

import csv
import re

import pandas as pd

from mesh.study.export import export, load_tidy
from mesh.study.simulate import simulate

ISO = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z")
INT = re.compile(r"-?\d+")
STUDY = 'layouts = ["cramped_room"]\nround_s = 3.0\ntutorial_s = 1.0\nagents = ["greedy", "random"]\n'


def _csv(path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_the_export_writes_integers_and_iso_times(tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text(STUDY)
    db = f"sqlite:///{tmp_path}/sim.db"
    assert simulate(2, db, config=str(cfg), seed=1)["completed"] == 2
    out = tmp_path / "export"
    export(db, out)

    checks = {  # table: (integer columns, moment columns)
        "participants": (["age", "slot", "block", "latin_row", "agent_rotation", "label_rotation", "agent_index",
                          "screen_width", "screen_height"], ["created_at", "completed_at"]),
        "rounds": (["round_index", "layout_position", "agent_index", "attempt", "aborted_attempts", "soups",
                    "key_presses", "focus_losses", "q1", "q2", "q3", "q4", "latin_row", "config_id"],
                   ["started_at", "finished_at"]),
        "preferences": (["layout_position"], []),
        "participants_raw": (["id", "number", "stage"], ["created_at", "updated_at", "last_seen", "completed_at"]),
        # the tutorial's round_index and layout_position are missing: empty, never NaN or 1.0
        "rounds_raw": (["id", "participant_id", "stage_index", "attempt", "round_index", "layout_position", "run_id",
                        "n_steps", "soups", "key_presses", "focus_losses"], ["started_at", "finished_at"]),
        "answers": (["id", "participant_id", "stage_index"], ["created_at"]),
        "configs": (["id"], ["started_at"]),
        "steps": (["id", "round_id", "t", "a0", "a1", "e0", "e1"], []),
        "keypresses": (["round_id", "t", "action"], []),
    }
    for name, (ints, moments) in checks.items():
        rows = _csv(out / f"{name}.csv")
        assert rows, name
        for col in ints:
            values = [r[col] for r in rows]
            assert all(v == "" or INT.fullmatch(v) for v in values), (name, col, values[:5])
            assert any(v != "" for v in values), (name, col)
        for col in moments:
            assert all(ISO.fullmatch(r[col]) for r in rows), (name, col, [r[col] for r in rows][:3])
        pq = pd.read_parquet(out / f"{name}.parquet")
        for col in ints:
            assert pd.api.types.is_integer_dtype(pq[col]), (name, col, pq[col].dtype)
        for col in moments:
            assert pq[col].map(lambda v: bool(ISO.fullmatch(v))).all(), (name, col)
    raw = _csv(out / "rounds_raw.csv")
    assert {r["round_index"] for r in raw if r["kind"] == "tutorial"} == {""}

    # the files hold the very values the analysis loads (load_tidy keeps plain numpy types for it)
    tidy = load_tidy(db)
    parts, rounds = tidy["participants"], tidy["rounds"]
    written = pd.read_csv(out / "participants.csv")
    assert written["age"].tolist() == parts["age"].astype(int).tolist()
    assert written["created_at"].tolist() == [
        pd.Timestamp(t, unit="s", tz="UTC").strftime("%Y-%m-%dT%H:%M:%S.%fZ") for t in parts["created_at"]]
    assert (written["completed_at"] > written["created_at"]).all()  # ISO strings of one width sort as times
    written_rounds = pd.read_csv(out / "rounds.csv")
    assert (written_rounds[["q1", "q2", "q3", "q4"]].to_numpy() == rounds[["q1", "q2", "q3", "q4"]].to_numpy()).all()
    assert rounds["q1"].dtype == "float64" and (written_rounds["finished_at"] > written_rounds["started_at"]).all()
