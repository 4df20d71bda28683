"""The tidy-table contract between the study export and the analysis, and its validation.

``mesh.study.export.load_tidy`` returns these tables; :func:`validate_tables` checks the required
columns and coerces types so that the rest of the analysis can trust them.
"""

from __future__ import annotations

import pandas as pd

from mesh.analysis.errors import AnalysisError

LIKERT_ITEMS: tuple[str, ...] = ("q1", "q2", "q3", "q4")
FLUENCY_COLUMNS: tuple[str, ...] = ("human_idle_s", "robot_idle_s", "concurrent_s", "functional_delay_s")

REQUIRED_COLUMNS: dict[str, tuple[str, ...]] = {
    "participants": ("participant", "completed", "condition_order"),
    "rounds": (
        "participant",
        "layout",
        "agent",
        "round_index",
        "soups",
        "key_presses",
        *FLUENCY_COLUMNS,
        *LIKERT_ITEMS,
    ),
    "preferences": ("participant", "layout", "choice"),
}

_TRUE_STRINGS = {"true", "t", "yes", "y", "1"}


def _as_bool(values: pd.Series) -> pd.Series:
    """Coerce a ``completed`` column (bool, 0/1 or 'true'/'false' strings) to bool; missing is False."""
    if values.dtype == bool:
        return values
    if pd.api.types.is_numeric_dtype(values):
        return values.fillna(0).astype(float) != 0
    return values.astype(str).str.strip().str.lower().isin(_TRUE_STRINGS)


def _check_columns(name: str, table: pd.DataFrame) -> None:
    missing = [c for c in REQUIRED_COLUMNS[name] if c not in table.columns]
    if missing:
        raise AnalysisError(f"The {name} table is missing required column(s): {', '.join(missing)}.")


def validate_tables(tables: dict[str, pd.DataFrame]) -> dict[str, pd.DataFrame]:
    """Check the required tables and columns and return coerced copies.

    ``participants`` and ``rounds`` are required; ``preferences`` may be absent (no preference test).
    The optional ``participants.simulated`` column is coerced to bool (False when absent).
    Raises :class:`AnalysisError` naming the first table with missing columns.
    """
    for name in ("participants", "rounds"):
        if name not in tables or tables[name] is None:
            raise AnalysisError(f"The {name} table is missing from the study tables.")
    prefs = tables.get("preferences")
    if prefs is None:
        prefs = pd.DataFrame(columns=list(REQUIRED_COLUMNS["preferences"]))
    out = {"participants": tables["participants"], "rounds": tables["rounds"], "preferences": prefs}
    for name, table in out.items():
        _check_columns(name, table)

    participants = out["participants"].copy()
    participants["participant"] = participants["participant"].astype(str)
    participants["completed"] = _as_bool(participants["completed"])
    # optional: whether the participant was simulated (``mesh study simulate``); absent means people
    participants["simulated"] = _as_bool(participants["simulated"]) if "simulated" in participants else False
    participants = participants.drop_duplicates("participant", keep="last").reset_index(drop=True)

    rounds = out["rounds"].copy()
    for col in ("participant", "layout", "agent"):
        rounds[col] = rounds[col].astype(str)
    numeric = ("round_index", "soups", "key_presses", *FLUENCY_COLUMNS, *LIKERT_ITEMS)
    for col in numeric:
        rounds[col] = pd.to_numeric(rounds[col], errors="coerce").astype(float)

    prefs = out["preferences"].copy()
    for col in ("participant", "layout", "choice"):
        prefs[col] = prefs[col].astype(str)
    return {"participants": participants, "rounds": rounds.reset_index(drop=True), "preferences": prefs}
