"""Your own data: a CSV or JSONL of (team, time, player, subtask) rows, for any domain.

Required columns: ``team`` (any id), ``time`` (number or timestamp; ``t`` is accepted too),
``player`` (any label, e.g. 0/1 or "human"/"robot") and ``subtask`` (any names). Optional:
``layout`` (one fit per value; otherwise the whole file is one dataset), ``split`` (``train``/
``test``, needed by ``--protocol train``) and ``score`` (5 per soup; else soups are the count of
``serve_soup`` events, when that subtask exists). The alphabet is every (player, subtask) pair in the
file, players and subtasks each sorted; pass ``subtasks=`` / ``players=`` to fix it, so that a name
outside it is an error rather than a new symbol.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from mesh.strategy.alphabet import Alphabet
from mesh.strategy.errors import StrategyError

REQUIRED = ("team", "player", "subtask")


def read_events(path: Path) -> pd.DataFrame:
    """Read a CSV (``.csv``) or JSON-lines (``.jsonl``/``.ndjson``/``.json``) event file."""
    path = Path(path)
    if not path.is_file():
        raise StrategyError(f"The event file {path} does not exist.")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            df = pd.read_csv(path, dtype={"team": str, "subtask": str})
        elif suffix in (".jsonl", ".ndjson", ".json"):
            df = pd.read_json(path, lines=True, dtype={"team": str, "subtask": str})
        else:
            raise StrategyError(f"The event file {path} must end in .csv or .jsonl (got {suffix or 'no suffix'!r}).")
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise StrategyError(f"The event file {path} cannot be parsed: {str(exc).splitlines()[0]}.") from None
    return normalise_events(df, source=str(path))


def normalise_events(df: pd.DataFrame, source: str = "the event table") -> pd.DataFrame:
    """Check columns and give a numeric ``time`` column (timestamps become seconds)."""
    if "time" not in df.columns and "t" in df.columns:
        df = df.rename(columns={"t": "time"})
    missing = [c for c in (*REQUIRED, "time") if c not in df.columns]
    if missing:
        raise StrategyError(
            f"{source} lacks the column(s) {', '.join(missing)}; it needs team, time, player and subtask."
        )
    if df.empty:
        raise StrategyError(f"{source} has no rows.")
    df = df.copy()
    time = pd.to_numeric(df["time"], errors="coerce")
    if time.isna().any():
        stamps = pd.to_datetime(df["time"], errors="coerce")
        if stamps.isna().any():
            bad = df.loc[stamps.isna(), "time"].iloc[0]
            raise StrategyError(f"{source} has a time {bad!r} that is neither a number nor a timestamp.")
        time = (stamps - stamps.min()).dt.total_seconds()
    df["time"] = time
    df["team"] = df["team"].astype(str)
    return df


def alphabet_for(df: pd.DataFrame, players: Sequence | None = None, subtasks: Sequence[str] | None = None) -> Alphabet:
    """The alphabet of an event table; ``players``/``subtasks`` fix either half."""
    events = df[df["subtask"].notna() & (df["subtask"].astype(str).str.strip() != "")]
    seen = Alphabet.from_values(events["player"].tolist() or [0], events["subtask"].astype(str).tolist() or ["none"])
    return Alphabet(tuple(players) if players else seen.players, tuple(subtasks) if subtasks else seen.subtasks)


def select_protocol(df: pd.DataFrame, protocol: str, source: str = "the event table") -> pd.DataFrame:
    """Rows of ``protocol``: ``all`` keeps every team, ``train`` the rows whose split is train."""
    if protocol == "all":
        return df
    if "split" not in df.columns:
        raise StrategyError(f"--protocol train needs a 'split' column in {source}, and there is none.")
    out = df[df["split"].astype(str) == "train"]
    if out.empty:
        raise StrategyError(f"{source} has no rows with split 'train'.")
    return out
