"""Export the study database: raw and tidy tables (CSV and Parquet) and the rounds as trials.

``load_tidy(db_url)`` is the contract with the analysis (``mesh.analysis``): three DataFrames,
``participants`` (with ``simulated``: a bot of ``mesh study simulate``), ``rounds`` (one row per
played main round) and ``preferences``.

Every exported table is typed as what it holds, the same in CSV and Parquet: counts, indices, ages and
Likert answers are integers (pandas' nullable ``Int64`` where a value may be missing, so a CSV
says ``34``, never ``34.0``), flags are booleans, and moments (``*_at``, ``last_seen``) are
ISO-8601 UTC strings to the microsecond (``2026-12-25T00:00:26.123456Z``). The step-level clocks
(``steps.server_ts``, the key log's ``client_ts`` and ``server_ts``) stay seconds or milliseconds
since 1970, for arithmetic on latencies. :func:`load_tidy` gives the analysis the tidy tables with
plain numpy types (seconds since 1970, floats where a value may be missing), as it always has.
"""

from __future__ import annotations

import io
import json
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import sqlalchemy as sa

from mesh.data.subtasks import subtask_table
from mesh.data.trials import Trial, save_store
from mesh.env.events import EV_SERVE_SOUP
from mesh.env.layout import Layout, load_layout, parse_layout
from mesh.env.state import GameState
from mesh.errors import MeshError
from mesh.paths import atomic_write
from mesh.study.protocol import decode_state
from mesh.study.schema import answers, open_engine, participants, require_existing, rounds, server_runs, steps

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


ISO_FORMAT = "%Y-%m-%dT%H:%M:%S.%fZ"
MOMENT_COLUMNS = frozenset({"created_at", "updated_at", "last_seen", "completed_at", "started_at", "finished_at"})


def iso_utc(col: pd.Series) -> pd.Series:
    """Seconds since 1970 as ISO-8601 UTC strings to the microsecond; a missing value stays None."""
    num = pd.to_numeric(col, errors="coerce").astype("float64")
    micros = (num * 1e6).round().astype("Int64")
    text = pd.to_datetime(micros, unit="us", utc=True).dt.strftime(ISO_FORMAT).astype(object)
    return pd.Series(text.where(num.notna(), None).tolist(), index=col.index, name=col.name, dtype=object)


def whole(col: pd.Series) -> pd.Series:
    """``col`` as integers (nullable ``Int64``: missing values stay missing)."""
    return pd.to_numeric(col, errors="coerce").astype("Int64")


def typed_raw(df: pd.DataFrame, table: sa.Table) -> pd.DataFrame:
    """A table read as it is stored, typed by its schema for the export: integers, booleans, moments
    as ISO-8601 UTC strings (:data:`MOMENT_COLUMNS`)."""
    out = df.copy()
    for col in table.columns:
        if col.name not in out:
            continue
        if col.name in MOMENT_COLUMNS:
            out[col.name] = iso_utc(out[col.name])
        elif isinstance(col.type, sa.Integer):
            out[col.name] = whole(out[col.name])
        elif isinstance(col.type, sa.Boolean):
            out[col.name] = out[col.name].astype("boolean")
    return out


# the integer columns of the tidy tables (``load_tidy`` gives the analysis floats where a value may be missing)
TIDY_INTEGERS = frozenset({"age", "slot", "block", "latin_row", "agent_rotation", "label_rotation", "agent_index",
                           "screen_width", "screen_height", "round_index", "layout_position", "attempt",
                           "aborted_attempts", "soups", "key_presses", "focus_losses", "q1", "q2", "q3", "q4",
                           "config_id", "pair_index", "chef"})


def typed_tidy(df: pd.DataFrame) -> pd.DataFrame:
    """A tidy table (:func:`load_tidy`) as the export writes it: :data:`TIDY_INTEGERS` as integers,
    moments as ISO-8601 UTC strings."""
    out = df.copy()
    for col in out.columns:
        if col in MOMENT_COLUMNS:
            out[col] = iso_utc(out[col])
        elif col in TIDY_INTEGERS:
            out[col] = whole(out[col])
    return out


def _read(eng: sa.Engine, table: sa.Table, where=None) -> pd.DataFrame:
    q = sa.select(table)
    if where is not None:
        q = q.where(where)
    with eng.connect() as c:
        return pd.DataFrame(c.execute(q).mappings().all(), columns=[col.name for col in table.columns])


def _payloads(ans: pd.DataFrame, kind: str, columns: list[str]) -> pd.DataFrame:
    """The answers of one kind: ``participant_id``, ``stage_index`` and the payload's ``columns``."""
    sub = ans[ans["kind"] == kind]
    data = pd.json_normalize(sub["payload"].map(json.loads).tolist())
    data = data.reindex(columns=columns)
    data.index = sub.index
    return pd.concat([sub[["participant_id", "stage_index"]], data], axis=1)


def _as_python(col: pd.Series) -> pd.Series:
    """``col`` with missing values as None and its dtype inferred from the Python values (all None:
    object), as a table built from rows of Python values would have it."""
    return pd.Series(col.astype(object).where(col.notna(), None).tolist(), index=col.index, name=col.name)


def _stages(ps: pd.DataFrame) -> pd.DataFrame:
    """Every participant's plan, one row per stage: ``participant_id``, ``stage_index``, ``layout_position``."""
    plans = ps[["id"]].assign(stage=ps["plan"].map(json.loads)).explode("stage").dropna(subset=["stage"])
    stages = pd.json_normalize(plans["stage"].tolist()).reindex(columns=["layout_position"])
    return pd.DataFrame({"participant_id": plans["id"].to_numpy(),
                         "stage_index": plans.groupby("id").cumcount().to_numpy(),
                         "layout_position": stages["layout_position"].to_numpy()})


def _aborted(rs: pd.DataFrame) -> pd.Series:
    """Aborted attempts per (participant, stage) of a rounds table."""
    return rs[rs["status"] == "aborted"].groupby(["participant_id", "stage_index"]).size().rename("aborted_attempts")


def _tidy(eng: sa.Engine, pairs: bool = False) -> dict[str, pd.DataFrame]:
    """participants (one row each, demographics, Prolific ids, condition), rounds (one row per played
    main round; soups are the unit of performance), preferences."""
    ps = _read(eng, participants)
    runs = _read(eng, server_runs)
    ans = _read(eng, answers)
    cond = pd.json_normalize(ps["condition"].map(json.loads).tolist()).reindex(
        columns=["block", "latin_row", "agent_rotation", "label_rotation", "agent_index"])
    cond.index = ps.index
    demo = _payloads(ans, "demographics", ["age", "gender"]).drop(columns="stage_index")
    check = _payloads(ans, "check", ["width", "height", "touch"]).drop(columns="stage_index")
    completed_at = ps["completed_at"].astype("float64")
    parts = pd.concat([ps, cond], axis=1).assign(
        participant=ps["pid"].astype(str), completed=ps["completed"].astype(bool),
        condition_order=ps["condition_order"].astype(str), excluded=ps["flagged"].astype(bool),
        withdrawn=ps["withdrawn"].astype(bool), slot=ps["number"].astype(int),
        slot_released=ps["slot_released"].astype(bool), created_at=ps["created_at"].astype("float64"),
        completed_at=completed_at.where(completed_at.notna() & (completed_at != 0)),
        simulated=ps["simulated"].astype(bool), ended=ps["ended"].fillna("").astype(str))
    parts = (parts.merge(demo, how="left", left_on="id", right_on="participant_id")
             .merge(check.rename(columns={"width": "screen_width", "height": "screen_height"}), how="left",
                    left_on="id", right_on="participant_id"))
    for col in ("completed_at", "gender", "screen_width", "screen_height", "touch"):
        parts[col] = _as_python(parts[col])
    info = parts.set_index("id")[["participant", "excluded", "latin_row", "study_id", "session_id"]]
    parts = parts.reindex(columns=PARTICIPANT_COLUMNS).astype({"age": "Float64"})

    all_rounds = _read(eng, rounds, rounds.c.kind == "round")
    rs = all_rounds[all_rounds["status"] == "done"]
    likert = _payloads(ans, "likert", ["round_index", "q"])
    q = pd.DataFrame(likert["q"].tolist(), index=likert.index, columns=["q1", "q2", "q3", "q4"], dtype="float64")
    likert = pd.concat([likert[["participant_id"]], likert["round_index"].astype("int64"), q], axis=1)
    version = runs.set_index("id")["mesh_version"]
    r = (rs.astype({"round_index": "int64"})
         .merge(_aborted(all_rounds), how="left", left_on=["participant_id", "stage_index"], right_index=True)
         .merge(likert, how="left", on=["participant_id", "round_index"])
         .merge(info, how="left", left_on="participant_id", right_index=True))
    rounds_df = r.assign(
        aborted_attempts=r["aborted_attempts"].fillna(0).astype(int), focus_losses=r["focus_losses"].fillna(0).astype(int),
        mesh_version=r["run_id"].map(version).fillna(""), config_id=r["run_id"],
        **{c: r[c].astype(int) for c in ("layout_position", "agent_index", "attempt")},
        **{c: r[c].astype("float64") for c in ("human_idle_s", "robot_idle_s", "concurrent_s", "functional_delay_s",
                                                "started_at", "finished_at")})
    rounds_df = rounds_df.reindex(columns=ROUND_COLUMNS).sort_values(["participant", "round_index"])
    rounds_df = rounds_df.reset_index(drop=True).astype({"round_index": "int64", "soups": "int64",
                                                         "key_presses": "int64"})

    prefs = _payloads(ans, "preference", ["layout", "choice", "label"]).merge(
        _stages(ps), how="left", on=["participant_id", "stage_index"])
    prefs["participant"] = prefs["participant_id"].map(info["participant"])
    prefs["layout_position"] = prefs["layout_position"].astype("int64")  # every preference stage has one
    prefs_df = (prefs.reindex(columns=PREFERENCE_COLUMNS)
                .sort_values(["participant", "layout_position"], kind="stable").reset_index(drop=True))
    out = {"participants": parts, "rounds": rounds_df, "preferences": prefs_df}
    if pairs:  # the human-human rounds (not part of the agent comparison's contract)
        out["pair_rounds"] = _pair_rounds(eng, info)
    return out


def _pair_rounds(eng: sa.Engine, info: pd.DataFrame) -> pd.DataFrame:
    """One row per participant and played human-human round (the partner's round is another row);
    ``trial_id`` names the game's trial in ``trials.npz``."""
    rs = _read(eng, rounds, rounds.c.kind == "pair")
    done = rs[rs["status"] == "done"]
    layout = done["layout"].map(_layout_names(eng)).fillna(done["layout"]) if len(done) else done["layout"]
    r = (done.assign(layout=layout)
         .merge(_aborted(rs), how="left", left_on=["participant_id", "stage_index"], right_index=True)
         .merge(info, how="left", left_on="participant_id", right_index=True))
    out = r.assign(
        partner=r["partner_id"].map(info["participant"]), pair_index=r["round_index"].astype("int64"),
        chef=1 - r["agent_index"].astype(int), attempt=r["attempt"].astype(int),
        soups=r["soups"].astype("int64"), key_presses=r["key_presses"].astype("int64"),
        aborted_attempts=r["aborted_attempts"].fillna(0).astype(int), focus_losses=r["focus_losses"].fillna(0).astype(int),
        trial_id=r["layout"] + "-pair-" + r["pair_round_id"].astype("int64").astype(str),
        **{c: r[c].astype("float64") for c in ("human_idle_s", "robot_idle_s", "concurrent_s", "functional_delay_s",
                                                "started_at", "finished_at")})
    return out.reindex(columns=PAIR_ROUND_COLUMNS).reset_index(drop=True)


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
        orders = _round_orders(r, st)
        if orders:  # hidden orders: 5 per soup that paid, as the 2019 data count every soup
            serves = np.rint(st["reward"].to_numpy(np.float64) / orders["order_value"]).astype(int)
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
            recorded_reward=(5.0 * serves).astype(np.float32),
            score=5 * int(serves.sum()) if orders else 5 * int(r.soups), states=batch, **orders))
    return trials


def _round_orders(r, st: pd.DataFrame) -> dict:  # noqa: ANN001 - a row of the rounds table
    """A round's hidden orders as :class:`mesh.data.trials.Trial` fields (rounds.orders, steps.order_kind);
    {} for a round without orders."""
    blob = getattr(r, "orders", None)
    if not isinstance(blob, str) or not blob:
        return {}
    o = json.loads(blob)
    kinds = tuple(o["kinds"])
    index = {k: i for i, k in enumerate(kinds)}
    return {"orders": np.array([index.get(k, -1) for k in st["order_kind"]], np.int8),
            "order_seer": int(o["seer"]), "order_kinds": kinds, "order_value": float(o["value"]),
            "order_seed": None if o.get("seed") is None else int(o["seed"])}


KEYPRESS_COLUMNS = ["round_id", "t", "key", "action", "client_ts", "server_ts", "chef"]


def _keypresses(st: pd.DataFrame) -> pd.DataFrame:
    """One row per logged key event of the steps' key logs (human-human rounds add the chef who pressed)."""
    logs = st[["round_id", "t"]].assign(entry=st["keys"].map(json.loads)).explode("entry").dropna(subset=["entry"])
    entries = pd.DataFrame(logs["entry"].tolist(), index=logs.index, columns=range(4) if logs.empty else None)
    if 4 not in entries:
        entries[4] = None  # no human-human round
    out = pd.concat([logs[["round_id", "t"]], entries.set_axis(KEYPRESS_COLUMNS[2:], axis=1)], axis=1)
    out = out.reset_index(drop=True).reindex(columns=KEYPRESS_COLUMNS)
    return out.assign(**{c: whole(out[c]) for c in ("round_id", "t", "action", "chef")})


def _write_table(out: Path, name: str, df: pd.DataFrame) -> None:
    """``name``.csv and ``name``.parquet, each written atomically (never half a file)."""
    atomic_write(out / f"{name}.csv", lambda tmp: df.to_csv(tmp, index=False))
    atomic_write(out / f"{name}.parquet", lambda tmp: df.to_parquet(tmp, index=False))


def export(db_url: str, out_dir: str | Path) -> dict[str, int]:
    """Write every table as CSV and Parquet, ``trials.npz`` (the trial store format) and ``subtasks.csv``
    (the team subtask sequences, ``mesh strategies fit --input``'s format); returns row counts.
    Every file is written atomically."""
    require_existing(db_url)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    eng = open_engine(db_url)
    try:
        tables = {
            "participants_raw": typed_raw(_read(eng, participants), participants).drop(columns=["token_hash"]),
            "rounds_raw": typed_raw(_read(eng, rounds), rounds).drop(columns=["final_state"]),
            "answers": typed_raw(_read(eng, answers), answers),
            "configs": typed_raw(_read(eng, server_runs), server_runs),
        }
        st = _read(eng, steps)
        tables["keypresses"] = _keypresses(st)
        tables["steps"] = typed_raw(st, steps)
        tables.update({name: typed_tidy(df) for name, df in _tidy(eng, pairs=True).items()})
        counts = {}
        for name, df in tables.items():
            _write_table(out, name, df)
            counts[name] = len(df)
        trials = round_trials(eng)
        save_store(trials, out / "trials.npz")
        counts["trials"] = len(trials)
        sub = subtask_table(trials)  # the input of `mesh strategies fit --input subtasks.csv`
        atomic_write(out / "subtasks.csv", lambda tmp: sub.to_csv(tmp, index=False))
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
    """``main([DB_URL, OUT.zip])``: the server's export, run in its own process
    (:func:`mesh.study.priority.background_command`)."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: main([DB_URL, OUT.zip])", file=sys.stderr)
        return 2
    try:
        data = export_zip_bytes(args[0])
    except MeshError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    atomic_write(Path(args[1]), lambda tmp: Path(tmp).write_bytes(data))
    return 0
