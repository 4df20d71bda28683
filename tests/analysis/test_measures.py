"""Measures: subjective sum, Cronbach's alpha, complete-case cells, preference chi-square."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pingouin as pg
import pytest

from mesh.analysis.errors import AnalysisError
from mesh.analysis.measures import SUBJECTIVE, add_subjective, cell_data, cronbach_alpha
from mesh.analysis.preference import preference_tests
from mesh.analysis.synthetic import STUDY_AGENTS, STUDY_LAYOUTS, make_study

LAYOUTS, AGENTS = list(STUDY_LAYOUTS), list(STUDY_AGENTS)


def test_subjective_is_item_sum_and_missing_when_any_item_is():
    rounds = pd.DataFrame({"q1": [1, 5, 2], "q2": [2, 5, np.nan], "q3": [3, 5, 2], "q4": [4, 5, 2]})
    out = add_subjective(rounds)[SUBJECTIVE]
    assert out.iloc[0] == 10 and out.iloc[1] == 20 and np.isnan(out.iloc[2])


def test_cronbach_alpha_matches_pingouin_and_is_high_for_a_shared_latent():
    rounds = make_study(30, None, seed=2, missing_q_rate=0.1)["rounds"]
    items = rounds[["q1", "q2", "q3", "q4"]].dropna()
    assert cronbach_alpha(rounds) == pytest.approx(pg.cronbach_alpha(data=items)[0])
    assert cronbach_alpha(rounds) > 0.8
    rng = np.random.default_rng(0)
    noise = pd.DataFrame(rng.integers(1, 6, (300, 4)), columns=["q1", "q2", "q3", "q4"])
    assert abs(cronbach_alpha(noise)) < 0.3
    assert cronbach_alpha(noise.iloc[:1]) is None


def test_cell_data_drops_participants_with_a_missing_cell_and_counts_them():
    rounds = make_study(20, None, seed=4, n_missing_cell=3)["rounds"]
    cd = cell_data(rounds, "soups", LAYOUTS, AGENTS)
    assert cd.n_dropped == 3 and cd.cells.shape == (17, 5, 2)
    assert "3 participant(s) dropped" in cd.note
    assert len(cd.long) == 17 * 10 and not cd.long["soups"].isna().any()


def test_cell_data_averages_repeated_rounds_and_ignores_nan_values():
    rounds = make_study(3, None, seed=1)["rounds"]
    extra = rounds.iloc[[0]].assign(soups=rounds["soups"].iloc[0] + 4)
    nan_row = rounds.iloc[[0]].assign(soups=np.nan)
    cd = cell_data(pd.concat([rounds, extra, nan_row]), "soups", LAYOUTS, AGENTS)
    r0 = rounds.iloc[0]
    cell = cd.long[
        (cd.long.participant == r0.participant) & (cd.long.layout == r0.layout) & (cd.long.agent == r0.agent)
    ]
    assert cell["soups"].item() == r0["soups"] + 2


def test_measure_missing_for_everybody_raises_a_clear_error():
    rounds = make_study(10, None, seed=1)["rounds"].assign(functional_delay_s=np.nan)
    with pytest.raises(
        AnalysisError, match="'functional_delay_s' has a complete set of .* for 0 participant"
    ):
        cell_data(rounds, "functional_delay_s", LAYOUTS, AGENTS)


def test_preference_chi_square_reproduces_the_papers_forced_coordination_value():
    # 125 participants, 86 vs 39 gives the paper's chi2 = 17.67
    prefs = pd.DataFrame(
        {
            "participant": [f"p{i}" for i in range(125)],
            "layout": "forced_coordination",
            "choice": ["mesh"] * 86 + ["baseline"] * 39,
        }
    )
    row = preference_tests(prefs, ["forced_coordination", "cramped_room"], AGENTS).set_index("layout")
    assert row.loc["forced_coordination", "chi2"] == pytest.approx(17.672, abs=1e-3)
    assert (
        row.loc["forced_coordination", "p"] < 0.001 and row.loc["forced_coordination", "preferred"] == "mesh"
    )
    assert row.loc["forced_coordination", "n_baseline"] == 39
    assert row.loc["cramped_room", "n"] == 0 and np.isnan(row.loc["cramped_room", "p"])


def test_preference_counts_agents_with_no_votes_and_ignores_unknown_choices():
    prefs = pd.DataFrame(
        {"participant": list("abcd"), "layout": "x", "choice": ["mesh", "mesh", "mesh", "robot?"]}
    )
    row = preference_tests(prefs, ["x"], AGENTS).iloc[0]
    assert row["n"] == 3 and row["n_baseline"] == 0 and row["chi2"] == pytest.approx(3.0)
