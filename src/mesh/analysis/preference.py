"""Forced-choice agent preference: a chi-square test against a uniform split, per layout."""

from __future__ import annotations

import pandas as pd
from scipy import stats


def preference_tests(prefs: pd.DataFrame, layouts: list[str], agents: list[str]) -> pd.DataFrame:
    """One row per layout: counts per agent, ``chi2`` and ``p`` (scipy.stats.chisquare, uniform
    expected counts over ``agents``), ``n`` answers and the ``preferred`` agent (None on a tie).

    Choices naming no agent of the study are ignored (the caller counts them). A layout with no
    answers gets NaN ``chi2``/``p``.
    """
    rows = []
    for layout in layouts:
        sub = prefs[(prefs["layout"] == layout) & prefs["choice"].isin(agents)]
        counts = sub["choice"].value_counts().reindex(agents, fill_value=0)
        n = int(counts.sum())
        row: dict = {"layout": layout, "n": n, **{f"n_{a}": int(counts[a]) for a in agents}}
        if n == 0:
            row.update(chi2=float("nan"), p=float("nan"), preferred=None)
        else:
            chi2, p = stats.chisquare(counts.to_numpy())
            top = counts[counts == counts.max()]
            row.update(chi2=float(chi2), p=float(p), preferred=top.index[0] if len(top) == 1 else None)
        rows.append(row)
    return pd.DataFrame(rows)
