"""The study's measures: which columns are analysed, the subjective-fluency sum, Cronbach's alpha,
and the (participant, layout, agent) cell table each ANOVA runs on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import pingouin as pg

from mesh.analysis.errors import AnalysisError
from mesh.analysis.tables import LIKERT_ITEMS

SUBJECTIVE = "subjective_fluency"

#: Measure name -> (human label, which direction is better for the team: +1 higher, -1 lower).
MEASURES: dict[str, tuple[str, int]] = {
    "soups": ("Orders served", +1),
    "human_idle_s": ("Human idle time (s)", -1),
    "robot_idle_s": ("Robot idle time (s)", -1),
    "concurrent_s": ("Concurrent activity (s)", +1),
    "functional_delay_s": ("Functional delay (s)", -1),
    SUBJECTIVE: ("Subjective fluency (sum of 4 items)", +1),
}
DEFAULT_MEASURES: tuple[str, ...] = tuple(MEASURES)


def add_subjective(rounds: pd.DataFrame) -> pd.DataFrame:
    """Copy of ``rounds`` with ``subjective_fluency`` = q1+q2+q3+q4 (NaN when any item is missing)."""
    out = rounds.copy()
    out[SUBJECTIVE] = out[list(LIKERT_ITEMS)].sum(axis=1, min_count=len(LIKERT_ITEMS))
    return out


def cronbach_alpha(rounds: pd.DataFrame) -> float | None:
    """Cronbach's alpha of the four Likert items over all answered rounds (listwise), or None.

    Each (participant, round) answer is one row, as the paper pools the ratings of every round.
    """
    items = rounds[list(LIKERT_ITEMS)].dropna()
    if len(items) < 2:
        return None
    alpha, _ = pg.cronbach_alpha(data=items, nan_policy="listwise")
    return float(alpha) if np.isfinite(alpha) else None


@dataclass
class CellData:
    """Complete-case long table for one measure: one mean per (participant, layout, agent)."""

    measure: str
    long: pd.DataFrame
    n_dropped: int
    note: str | None


def cell_data(rounds: pd.DataFrame, measure: str, layouts: list[str], agents: list[str]) -> CellData:
    """Average the measure per (participant, layout, agent) and keep participants with every cell.

    A participant missing any (layout, agent) cell, or with a NaN there, is dropped from this
    measure, and counted. Raises :class:`AnalysisError` if fewer than two participants are left.
    """
    if measure not in rounds.columns:
        raise AnalysisError(f"Measure {measure!r} is not a column of the rounds table.")
    grid = rounds.pivot_table(
        index="participant", columns=["layout", "agent"], values=measure, aggfunc="mean", dropna=False
    )
    full = pd.MultiIndex.from_product([layouts, agents], names=["layout", "agent"])
    grid = grid.reindex(columns=full)
    complete = grid.dropna(axis=0, how="any")
    n_dropped = len(grid) - len(complete)
    if len(complete) < 2:
        raise AnalysisError(
            f"Measure {measure!r} has a complete set of (layout, agent) cells for {len(complete)} "
            f"participant(s); the repeated-measures ANOVA needs at least 2."
        )
    long = complete.stack(["layout", "agent"], future_stack=True).rename(measure).reset_index()
    note = None
    if n_dropped:
        note = f"{measure}: {n_dropped} participant(s) dropped for missing (layout, agent) cells."
    return CellData(measure, long, n_dropped, note)
