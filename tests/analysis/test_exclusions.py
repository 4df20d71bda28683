"""Exclusion rules, their order and their counts."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mesh.analysis.exclusions import apply_exclusions, sqrt_key_press_z
from mesh.analysis.synthetic import make_study
from mesh.analysis.tables import validate_tables


def _tables(**kw):
    return validate_tables(make_study(30, None, seed=5, **kw))


def test_counts_by_rule_match_the_simulated_problems():
    t = _tables(n_incomplete=3, n_low_key_presses=2, n_key_press_outliers=1)
    exc = apply_exclusions(t["participants"], t["rounds"])
    assert exc.counts == {"incomplete": 3, "low_key_presses": 2, "out_of_design": 0, "key_press_outlier": 1}
    assert len(exc.included) == 27
    by = exc.table.set_index("participant")["excluded_by"]
    incomplete = set(t["participants"].loc[~t["participants"]["completed"], "participant"])
    assert set(by[by == "incomplete"].index) == incomplete
    low = by[by == "low_key_presses"].index
    assert (exc.table.set_index("participant").loc[low, "min_key_presses"] < 10).all()


def test_first_matching_rule_wins_and_threshold_is_configurable():
    t = _tables(n_incomplete=0)
    rounds = t["rounds"].copy()
    first = t["participants"]["participant"].iloc[0]
    rounds.loc[rounds["participant"] == first, "key_presses"] = 5  # low in every round
    participants = t["participants"].copy()
    participants.loc[0, "completed"] = False
    exc = apply_exclusions(participants, rounds)
    assert exc.counts["incomplete"] == 1 and exc.counts["low_key_presses"] == 0
    assert apply_exclusions(t["participants"], rounds, min_key_presses=4).counts["low_key_presses"] == 0
    assert apply_exclusions(t["participants"], rounds).counts["low_key_presses"] == 1


def test_outlier_rule_uses_sqrt_of_mean_key_presses():
    ids = [f"p{i}" for i in range(40)]
    mean_kp = np.r_[np.full(39, 100.0), 400.0]
    mean_kp[:39] += np.linspace(-20, 20, 39)
    rounds = pd.DataFrame({"participant": ids, "key_presses": mean_kp})
    z = sqrt_key_press_z(rounds, ids)
    root = np.sqrt(mean_kp)
    assert z["p39"] == pytest.approx((root[-1] - root.mean()) / root.std(ddof=1))
    participants = pd.DataFrame({"participant": ids, "completed": True})
    exc = apply_exclusions(participants, rounds)
    assert exc.counts["key_press_outlier"] == 1 and "p39" not in exc.included
    # a stricter cut-off only changes the outlier rule
    assert apply_exclusions(participants, rounds, outlier_sd=10).counts["key_press_outlier"] == 0


def test_participant_without_rounds_counts_as_incomplete_and_unknown_rounds_are_noted():
    t = _tables()
    participants = pd.concat(
        [
            t["participants"],
            pd.DataFrame([{"participant": "ghost", "completed": True, "condition_order": ""}]),
        ]
    )
    rounds = pd.concat([t["rounds"], t["rounds"].iloc[:2].assign(participant="stranger")])
    exc = apply_exclusions(participants, rounds)
    assert exc.counts["incomplete"] == 1 and "ghost" not in exc.included
    assert "stranger" not in exc.included and any(
        "absent from the participants table" in n for n in exc.notes
    )
