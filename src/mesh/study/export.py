"""Export the study database: raw and tidy tables (CSV and Parquet) and the rounds as trials.

``load_tidy(db_url)`` is the contract with the analysis (``mesh.analysis``): three DataFrames,
``participants`` (with ``simulated``: a bot of ``mesh study simulate``), ``rounds`` (one row per
played main round) and ``preferences``.
"""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import sqlalchemy as sa

from mesh.env.events import EV_SERVE_SOUP
from mesh.env.layout import Layout, load_layout, parse_layout
from mesh.env.state import GameState
from mesh.study.db import answers, open_engine, participants, require_existing, rounds, server_runs, steps
from mesh.study.protocol import decode_state

PARTICIPANT_COLUMNS = ["participant", "completed", "condition_order", "excluded", "withdrawn", "study_id",
                       "session_id", "age", "gender", "slot", "slot_released", "block", "latin_row",
                       "agent_rotation", "label_rotation", "agent_index", "completion_code", "created_at",
                       "completed_at", "screen_width", "screen_height", "touch", "simulated", "ended"]
ROUND_COLUMNS = ["participant", "layout", "agent", "label", "round_index", "layout_position", "agent_index",
                 "attempt", "aborted_attempts", "soups", "key_presses", "excluded", "human_idle_s", "robot_idle_s",
                 "concurrent_s", "functional_delay_s", "focus_losses", "q1", "q2", "q3", "q4", "started_at",
                 "finished_at", "latin_row", "agent_hash", "mesh_version", "config_id", "study_id", "session_id"]
PREFERENCE_COLUMNS = ["participant", "layout", "layout_position", "choice", "label"]
PAIR_ROUND_COLUMNS = ["participant", "partner", "layout", "pair_index", "chef", "attempt", "aborted_attempts",
                      "soups", "key_presses", "excluded", "human_idle_s", "robot_idle_s", "concurrent_s",
                      "functional_delay_s", "focus_losses", "started_at", "finished_at", "trial_id", "study_id",
                      "session_id"]


def _read(eng: sa.Engine, table: sa.Table, where=None) -> pd.DataFrame:
    q = sa.select(table)
    if where is not None:
        q = q.where(where)
    with eng.connect() as c:
        return pd.DataFrame(c.execute(q).mappings().all(), columns=[col.name for col in table.columns])


def _tidy(eng: sa.Engine, pairs: bool = False) -> dict[str, pd.DataFrame]:
    """participants (one row each, demographics, Prolific ids, condition), rounds (one row per played
    main round; soups are the unit of performance), preferences."""
    ps = _read(eng, participants)
    runs = _read(eng, server_runs)
    version = dict(zip(runs["id"], runs["mesh_version"], strict=True))
    ans = _read(eng, answers)
    demo: dict[int, dict] = {}
    check: dict[int, dict] = {}
    likert: dict[tuple[int, int], list[int]] = {}
    prefs = []
    pid = dict(zip(ps["id"], ps["pid"], strict=True))
    plans = {r.id: json.loads(r.plan) for r in ps.itertuples()}
    for row in ans.itertuples():
        payload = json.loads(row.payload)
        if row.kind == "likert":
            likert[(row.participant_id, int(payload["round_index"]))] = payload["q"]
        elif row.kind == "demographics":
            demo[row.participant_id] = payload
        elif row.kind == "check":
            check[row.participant_id] = payload
        elif row.kind == "preference":
            st = plans[row.participant_id][int(row.stage_index)]
            prefs.append({"participant": pid[row.participant_id], "layout": payload["layout"],
                          "layout_position": st.get("layout_position"), "choice": payload["choice"],
                          "label": payload["label"]})
    part_rows = []
    info: dict[int, dict] = {}
    for r in ps.itertuples():
        cond = json.loads(r.condition)
        d, ck = demo.get(r.id, {}), check.get(r.id, {})
        row = {"participant": str(r.pid), "completed": bool(r.completed), "condition_order": str(r.condition_order),
               "excluded": bool(r.flagged), "withdrawn": bool(r.withdrawn), "study_id": r.study_id,
               "session_id": r.session_id, "age": d.get("age"), "gender": d.get("gender"), "slot": int(r.number),
               "slot_released": bool(r.slot_released), "block": cond["block"], "latin_row": cond["latin_row"],
               "agent_rotation": cond["agent_rotation"], "label_rotation": cond["label_rotation"],
               "agent_index": cond["agent_index"], "completion_code": r.completion_code,
               "created_at": float(r.created_at),
               "completed_at": float(r.completed_at) if r.completed_at == r.completed_at and r.completed_at else None,
               "screen_width": ck.get("width"), "screen_height": ck.get("height"), "touch": ck.get("touch"),
               "simulated": bool(r.simulated), "ended": str(r.ended or "")}
        part_rows.append(row)
        info[r.id] = row
    parts = pd.DataFrame(part_rows, columns=PARTICIPANT_COLUMNS).astype({"age": "Float64"})
    all_rounds = _read(eng, rounds, rounds.c.kind == "round")
    aborted = all_rounds[all_rounds["status"] == "aborted"].groupby(["participant_id", "stage_index"]).size()
    rs = all_rounds[all_rounds["status"] == "done"]
    out = []
    for r in rs.itertuples():
        q = likert.get((r.participant_id, int(r.round_index)), [np.nan] * 4)
        p = info[r.participant_id]
        out.append({"participant": p["participant"], "layout": r.layout, "agent": r.agent, "label": r.label,
                    "round_index": int(r.round_index), "layout_position": int(r.layout_position),
                    "agent_index": int(r.agent_index), "attempt": int(r.attempt),
                    "aborted_attempts": int(aborted.get((r.participant_id, r.stage_index), 0)),
                    "soups": int(r.soups), "key_presses": int(r.key_presses), "excluded": p["excluded"],
                    "human_idle_s": float(r.human_idle_s), "robot_idle_s": float(r.robot_idle_s),
                    "concurrent_s": float(r.concurrent_s), "functional_delay_s": float(r.functional_delay_s),
                    "focus_losses": int(r.focus_losses or 0),
                    "q1": float(q[0]), "q2": float(q[1]), "q3": float(q[2]), "q4": float(q[3]),
                    "started_at": float(r.started_at), "finished_at": float(r.finished_at),
                    "latin_row": p["latin_row"], "agent_hash": r.agent_hash,
                    "mesh_version": version.get(r.run_id, ""), "config_id": r.run_id,
                    "study_id": p["study_id"], "session_id": p["session_id"]})
    rounds_df = pd.DataFrame(out, columns=ROUND_COLUMNS).sort_values(["participant", "round_index"])
    rounds_df = rounds_df.reset_index(drop=True).astype({"round_index": "int64", "soups": "int64",
                                                         "key_presses": "int64"})
    prefs_df = pd.DataFrame(prefs, columns=PREFERENCE_COLUMNS)
    out = {"participants": parts, "rounds": rounds_df, "preferences": prefs_df}
    if pairs:  # the human-human rounds (not part of the agent comparison's contract)
        out["pair_rounds"] = _pair_rounds(eng, info)
    return out


def _pair_rounds(eng: sa.Engine, info: dict[int, dict]) -> pd.DataFrame:
    """One row per participant and played human-human round (the partner's round is another row);
    ``trial_id`` names the game's trial in ``trials.npz``."""
    rs = _read(eng, rounds, rounds.c.kind == "pair")
    aborted = rs[rs["status"] == "aborted"].groupby(["participant_id", "stage_index"]).size()
    names = _layout_names(eng)
    out = []
    for r in rs[rs["status"] == "done"].itertuples():
        p = info[r.participant_id]
        out.append({"participant": p["participant"], "partner": info[int(r.partner_id)]["participant"],
                    "layout": names.get(r.layout, r.layout), "pair_index": int(r.round_index),
                    "chef": 1 - int(r.agent_index), "attempt": int(r.attempt),
                    "aborted_attempts": int(aborted.get((r.participant_id, r.stage_index), 0)),
                    "soups": int(r.soups), "key_presses": int(r.key_presses), "excluded": p["excluded"],
                    "human_idle_s": float(r.human_idle_s), "robot_idle_s": float(r.robot_idle_s),
                    "concurrent_s": float(r.concurrent_s), "functional_delay_s": float(r.functional_delay_s),
                    "focus_losses": int(r.focus_losses or 0), "started_at": float(r.started_at),
                    "finished_at": float(r.finished_at),
                    "trial_id": pair_trial_id(names.get(r.layout, r.layout), int(r.pair_round_id)),
                    "study_id": p["study_id"], "session_id": p["session_id"]})
    return pd.DataFrame(out, columns=PAIR_ROUND_COLUMNS)


def pair_trial_id(layout_name: str, round_id: int) -> str:
    """The trial id of a human-human game: ``<layout>-pair-<round id of chef 0>``."""
    return f"{layout_name}-pair-{round_id}"


def stored_layout_texts(eng: sa.Engine) -> dict[str, str]:
    """{layout as configured: its .layout text} over every server run of the database."""
    texts: dict[str, str] = {}
    for blob in _read(eng, server_runs)["layouts"]:
        texts.update(json.loads(blob or "{}"))
    return texts


def study_layouts(eng: sa.Engine) -> dict[str, Layout]:
    """Every layout the study's server runs named (as configured: a name or a .layout path), parsed
    from the text the database keeps; a layout without a stored text is loaded by name."""
    texts = stored_layout_texts(eng)
    used = {str(x) for x in _read(eng, rounds)["layout"].unique()}
    out: dict[str, Layout] = {}
    for key in sorted(used | set(texts)):
        if key in texts:
            out[key] = parse_layout(texts[key], name=Path(key).stem if key.endswith(".layout") else key,
                                    where=f"layout '{key}' stored in the study database")
        else:
            out[key] = load_layout(key)
    return out


def _layout_names(eng: sa.Engine) -> dict[str, str]:
    return {k: v.name for k, v in study_layouts(eng).items()}


def load_tidy(db_url: str) -> dict[str, pd.DataFrame]:
    """The tidy tables ``participants``, ``rounds`` and ``preferences`` of a study database."""
    require_existing(db_url)
    eng = open_engine(db_url)
    try:
        return _tidy(eng)
    finally:
        eng.dispose()


def load_pair_rounds(db_url: str) -> pd.DataFrame:
    """The tidy ``pair_rounds`` table of a study database (one row per participant and human-human round)."""
    require_existing(db_url)
    eng = open_engine(db_url)
    try:
        return _tidy(eng, pairs=True)["pair_rounds"]
    finally:
        eng.dispose()


def round_trials(eng: sa.Engine, kinds: tuple[str, ...] = ("round", "pair")) -> list:
    """Every completed round (tutorial excluded) as a :class:`mesh.data.trials.Trial` (split "study"):
    a human-agent round (kind ``round``) per participant, a human-human game (kind ``pair``) once,
    from the round of the participant who played chef 0 (id ``<layout>-pair-<round id>``)."""
    from mesh.data.trials import Trial

    ps = _read(eng, participants)
    info = {r.id: (r.pid, int(r.number)) for r in ps.itertuples()}
    rs = _read(eng, rounds, (rounds.c.status == "done") & rounds.c.kind.in_(kinds))
    layouts = study_layouts(eng)
    trials = []
    for r in rs.itertuples():
        if r.kind == "pair" and int(r.pair_round_id) != int(r.id):
            continue  # the partner's copy of a game recorded under chef 0's round
        st = _read(eng, steps, steps.c.round_id == int(r.id)).sort_values("t")
        layout = layouts[r.layout]
        states = [decode_state(json.loads(s), layout) for s in st["state"]]
        states.append(decode_state(json.loads(r.final_state), layout))
        batch = GameState.concat(states)
        batch.t[:] = np.arange(len(states), dtype=np.int32)
        serves = ((st["e0"] == EV_SERVE_SOUP).astype(int) + (st["e1"] == EV_SERVE_SOUP).astype(int)).to_numpy()
        pid, number = info[r.participant_id]
        if r.kind == "pair":
            trial_id, worker = pair_trial_id(layout.name, int(r.id)), int(r.id)
        else:
            trial_id, worker = f"{layout.name}-study-{pid}-{int(r.round_index)}", number
        trials.append(Trial(
            layout=layout.name, trial_id=trial_id, split="study",
            worker=worker, grid=layout.grid, actions=st[["a0", "a1"]].to_numpy(np.int8),
            time_elapsed=(st["t"].to_numpy(np.float32) * float(r.step_ms) / 1000.0).astype(np.float32),
            timestamps=st["server_ts"].to_numpy(np.float64) * 1000.0,
            recorded_reward=(5.0 * serves).astype(np.float32), score=5 * int(r.soups), states=batch))
    return trials


def _keypresses(st: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for r in st.itertuples():
        for entry in json.loads(r.keys):  # human-human rounds add the chef who pressed
            key, action, client_ts, server_ts = entry[:4]
            rows.append({"round_id": r.round_id, "t": r.t, "key": key, "action": action,
                         "client_ts": client_ts, "server_ts": server_ts,
                         "chef": entry[4] if len(entry) > 4 else None})
    return pd.DataFrame(rows, columns=["round_id", "t", "key", "action", "client_ts", "server_ts", "chef"])


def export(db_url: str, out_dir: str | Path) -> dict[str, int]:
    """Write every table as CSV and Parquet, ``trials.npz`` (the trial store format) and ``subtasks.csv``
    (the team subtask sequences, ``mesh strategies fit --input``'s format); returns row counts."""
    from mesh.data.trials import save_store

    require_existing(db_url)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    eng = open_engine(db_url)
    try:
        tables = {
            "participants_raw": _read(eng, participants).drop(columns=["token_hash"]),
            "rounds_raw": _read(eng, rounds).drop(columns=["final_state"]),
            "answers": _read(eng, answers),
            "configs": _read(eng, server_runs),
        }
        st = _read(eng, steps)
        tables["keypresses"] = _keypresses(st)
        tables["steps"] = st
        tables.update(_tidy(eng, pairs=True))
        counts = {}
        for name, df in tables.items():
            df.to_csv(out / f"{name}.csv", index=False)
            df.to_parquet(out / f"{name}.parquet", index=False)
            counts[name] = len(df)
        trials = round_trials(eng)
        save_store(trials, out / "trials.npz")
        counts["trials"] = len(trials)
        from mesh.data.subtasks import subtask_table

        sub = subtask_table(trials)  # the input of `mesh strategies fit --input subtasks.csv`
        sub.to_csv(out / "subtasks.csv", index=False)
        counts["subtask_events"] = len(sub)
        return counts
    finally:
        eng.dispose()


def export_zip_bytes(db_url: str) -> bytes:
    """The export as a zip archive in memory (the researcher view's download)."""
    buf = io.BytesIO()
    with tempfile.TemporaryDirectory(prefix="mesh-export-") as tmp:
        export(db_url, tmp)
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(Path(tmp).iterdir()):
                z.write(f, f.name)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    """``python -m mesh.study.export DB_URL OUT.zip``: the server's export, run in its own process."""
    import sys

    from mesh.errors import MeshError
    from mesh.paths import atomic_write

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m mesh.study.export DB_URL OUT.zip", file=sys.stderr)
        return 2
    try:
        data = export_zip_bytes(args[0])
    except MeshError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    atomic_write(Path(args[1]), lambda tmp: Path(tmp).write_bytes(data))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
