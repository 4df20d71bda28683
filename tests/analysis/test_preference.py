"""Preference: exact binomial per layout beside the χ², per-participant majorities."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from mesh.analysis.preference import majority_summary, participant_majorities, preference_tests

AGENTS = ["mesh", "baseline"]


def test_layout_row_has_df_n_and_the_exact_binomial():
    prefs = pd.DataFrame(
        {
            "participant": [f"p{i}" for i in range(125)],
            "layout": "fc",
            "choice": ["mesh"] * 86 + ["baseline"] * 39,
        }
    )
    row = preference_tests(prefs, ["fc"], AGENTS).iloc[0]
    assert row["df"] == 1 and row["n"] == 125
    assert row["p_binom"] == pytest.approx(stats.binomtest(86, 125, 0.5).pvalue, rel=1e-12)
    # the exact test and the chi-square agree at this n, and the exact p is the larger one here
    assert 1e-5 < row["p"] < row["p_binom"] < 1e-4


def test_small_n_exact_binomial_differs_from_chi_square():
    # 5 of 6: chi2 p = 0.102, exact binomial p = 0.219
    prefs = pd.DataFrame(
        {"participant": list("abcdef"), "layout": "x", "choice": ["mesh"] * 5 + ["baseline"]}
    )
    row = preference_tests(prefs, ["x"], AGENTS).iloc[0]
    assert row["p"] == pytest.approx(0.1025, abs=1e-3) and row["p_binom"] == pytest.approx(0.21875)


def test_binomial_is_undefined_with_three_agents():
    prefs = pd.DataFrame({"participant": list("abc"), "layout": "x", "choice": ["a", "b", "a"]})
    row = preference_tests(prefs, ["x"], ["a", "b", "c"]).iloc[0]
    assert row["df"] == 2 and np.isnan(row["p_binom"]) and row["chi2"] == pytest.approx(2.0)


def test_participant_majorities_with_ties_and_unknown_choices():
    rows = []
    for pid, choices in {"a": "MMMBB", "b": "BBBMM", "c": "MMBB", "d": "MMMMM", "e": "M?"}.items():
        for i, c in enumerate(choices):
            rows.append(
                {
                    "participant": pid,
                    "layout": f"l{i}",
                    "choice": {"M": "mesh", "B": "baseline", "?": "robot"}[c],
                }
            )
    maj = participant_majorities(pd.DataFrame(rows), AGENTS).set_index("participant")
    assert pd.isna(maj.loc["c", "majority"])  # a tie
    assert maj["majority"].drop("c").to_dict() == {"a": "mesh", "b": "baseline", "d": "mesh", "e": "mesh"}
    assert maj.loc["e", "n_answers"] == 1 and maj.loc["c", "n_baseline"] == 2
    summary = majority_summary(maj.reset_index(), AGENTS)
    assert summary["counts"] == {"mesh": 3, "baseline": 1} and summary["tied"] == 1
    assert summary["n_decided"] == 4 and summary["n_participants"] == 5
    assert summary["p_binom"]["mesh"] == pytest.approx(stats.binomtest(3, 4, 0.5).pvalue)
    assert summary["p_binom"]["baseline"] == summary["p_binom"]["mesh"]
