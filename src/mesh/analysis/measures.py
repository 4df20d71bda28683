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


def cell_cube(
    rounds: pd.DataFrame, measure: str, layouts: list[str], agents: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``measure`` per (participant, layout, agent) as a (n, a, b) array (NaN for an empty
    cell), with the participant ids in row order. Rows of unlisted layouts/agents are ignored."""
    pid_codes, pids = pd.factorize(rounds["participant"], sort=True)
    li = pd.Index(layouts).get_indexer(rounds["layout"])
    ai = pd.Index(agents).get_indexer(rounds["agent"])
    y = rounds[measure].to_numpy(dtype=float)
    ok = (li >= 0) & (ai >= 0) & np.isfinite(y)
    shape = (len(pids), len(layouts), len(agents))
    flat = np.ravel_multi_index((pid_codes[ok], li[ok], ai[ok]), shape)
    size = int(np.prod(shape))
    total = np.bincount(flat, weights=y[ok], minlength=size)
    count = np.bincount(flat, minlength=size)
    with np.errstate(invalid="ignore", divide="ignore"):
        cube = np.where(count > 0, total / np.maximum(count, 1), np.nan).reshape(shape)
    return cube, np.asarray(pids, dtype=object)


def cube_to_long(
    cube: np.ndarray, pids: np.ndarray, layouts: list[str], agents: list[str], measure: str
) -> pd.DataFrame:
    """Long table (participant, layout, agent, measure) of a (n, a, b) array."""
    n, a, b = cube.shape
    return pd.DataFrame(
        {
            "participant": np.repeat(pids, a * b),
            "layout": np.tile(np.repeat(np.asarray(layouts, dtype=object), b), n),
            "agent": np.tile(np.asarray(agents, dtype=object), n * a),
            measure: cube.ravel(),
        }
    )


@dataclass
class CellData:
    """Complete cases of one measure: the (n, a, b) ``cells`` array, its long table and drop count."""

    measure: str
    cells: np.ndarray
    long: pd.DataFrame
    n_dropped: int
    note: str | None


def cell_data(rounds: pd.DataFrame, measure: str, layouts: list[str], agents: list[str]) -> CellData:
    """Average the measure per (participant, layout, agent) and keep participants with every cell.

    A participant missing any (layout, agent) cell, or with only NaN values there, is dropped from
    this measure, and counted. Raises :class:`AnalysisError` if fewer than two participants are left.
    """
    if measure not in rounds.columns:
        raise AnalysisError(f"Measure {measure!r} is not a column of the rounds table.")
    cube, pids = cell_cube(rounds, measure, layouts, agents)
    complete = ~np.isnan(cube).any(axis=(1, 2))
    n_complete = int(complete.sum())
    if n_complete < 2:
        raise AnalysisError(
            f"Measure {measure!r} has a complete set of (layout, agent) cells for {n_complete} "
            f"participant(s); the repeated-measures ANOVA needs at least 2."
        )
    cells = cube[complete]
    n_dropped = len(cube) - n_complete
    note = (
        f"{measure}: {n_dropped} participant(s) dropped for missing (layout, agent) cells."
        if n_dropped
        else None
    )
    return CellData(
        measure, cells, cube_to_long(cells, pids[complete], layouts, agents, measure), n_dropped, note
    )
