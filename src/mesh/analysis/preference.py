"""Forced-choice agent preference: per layout, a chi-square test against a uniform split and an exact
binomial test; per participant, which agent each person preferred in most layouts."""

from __future__ import annotations

import pandas as pd
from scipy import stats


def _binom_p(k: int, n: int, p: float) -> float:
    """Two-sided exact binomial p (scipy.stats.binomtest); NaN without trials."""
    return float(stats.binomtest(k, n, p).pvalue) if n > 0 else float("nan")


def preference_tests(prefs: pd.DataFrame, layouts: list[str], agents: list[str]) -> pd.DataFrame:
    """One row per layout: counts per agent, ``chi2``, its ``df`` and ``p`` (scipy.stats.chisquare,
    uniform expected counts over ``agents``), ``p_binom`` (two-sided exact binomial test of the
    first agent's count against 1/2; NaN unless there are exactly two agents), ``n`` answers and
    the ``preferred`` agent (None on a tie).

    Choices naming no agent of the study are ignored (the caller counts them). A layout with no
    answers gets NaN ``chi2``/``p``/``p_binom``.
    """
    rows = []
    for layout in layouts:
        sub = prefs[(prefs["layout"] == layout) & prefs["choice"].isin(agents)]
        counts = sub["choice"].value_counts().reindex(agents, fill_value=0)
        n = int(counts.sum())
        row: dict = {
            "layout": layout,
            "n": n,
            "df": len(agents) - 1,
            **{f"n_{a}": int(counts[a]) for a in agents},
        }
        if n == 0:
            row.update(chi2=float("nan"), p=float("nan"), p_binom=float("nan"), preferred=None)
        else:
            chi2, p = stats.chisquare(counts.to_numpy())
            top = counts[counts == counts.max()]
            p_binom = _binom_p(int(counts.iloc[0]), n, 0.5) if len(agents) == 2 else float("nan")
            row.update(
                chi2=float(chi2),
                p=float(p),
                p_binom=p_binom,
                preferred=top.index[0] if len(top) == 1 else None,
            )
        rows.append(row)
    return pd.DataFrame(rows)


def participant_majorities(prefs: pd.DataFrame, agents: list[str]) -> pd.DataFrame:
    """One row per participant with answers: ``n_answers``, the count per agent (``n_<agent>``) and
    ``majority``, the agent chosen in more layouts than any other (None on a tie)."""
    valid = prefs[prefs["choice"].isin(agents)]
    table = pd.crosstab(valid["participant"], valid["choice"]).reindex(columns=agents, fill_value=0)
    rows = []
    for pid, counts in table.iterrows():
        top = counts[counts == counts.max()]
        rows.append(
            {
                "participant": pid,
                "n_answers": int(counts.sum()),
                **{f"n_{a}": int(counts[a]) for a in agents},
                "majority": top.index[0] if len(top) == 1 else None,
            }
        )
    return pd.DataFrame(rows, columns=["participant", "n_answers", *[f"n_{a}" for a in agents], "majority"])


def majority_summary(majorities: pd.DataFrame, agents: list[str]) -> dict:
    """How many participants mostly preferred each agent, with exact binomial tests.

    ``counts``: participants whose majority is each agent; ``tied``: participants with no single
    majority (left out of the tests); ``n_decided``; ``p_binom``: per agent, the two-sided exact
    binomial test of its count among the decided participants against 1/len(agents) (with two
    agents both entries are the same test).
    """
    counts = {a: int((majorities["majority"] == a).sum()) for a in agents}
    n_decided = sum(counts.values())
    return {
        "n_participants": len(majorities),
        "counts": counts,
        "tied": len(majorities) - n_decided,
        "n_decided": n_decided,
        "p_binom": {a: _binom_p(counts[a], n_decided, 1 / len(agents)) for a in agents},
    }
