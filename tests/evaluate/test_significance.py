"""Holm over cells and Cohen's κ on hand-made tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mesh.evaluate.significance import cohen_kappa, holm, seed_spread, with_holm


@pytest.mark.parametrize("table, kappa", [
    ([[5, 0], [0, 5]], 1.0),  # perfect agreement
    ([[5, 5], [5, 5]], 0.0),  # guesses independent of the truth
    ([[20, 5], [10, 15]], 0.4),  # p_o = 0.7, p_e = 0.5
    ([[0, 10], [0, 0]], 0.0),  # always the wrong label, one label in truth: p_e = 0
    ([[10, 0], [0, 0]], 0.0),  # one label in truth and guesses: no agreement beyond chance to measure
    ([[45, 15], [25, 15]], 0.130435),  # p_o = 0.6, p_e = 0.54
    ([[0, 6, 0], [0, 0, 6], [6, 0, 0]], -0.5),  # every guess wrong, balanced: below chance
])
def test_kappa_on_hand_made_tables(table, kappa):
    assert cohen_kappa(table) == pytest.approx(kappa, abs=1e-6)


def test_kappa_is_not_accuracy():
    """Always naming the common label scores 80 % correct and κ 0."""
    table = np.array([[80, 0], [20, 0]])
    assert np.trace(table) / table.sum() == 0.8 and cohen_kappa(table) == 0.0


def test_kappa_rejects_non_square():
    with pytest.raises(ValueError):
        cohen_kappa([[1, 2, 3], [4, 5, 6]])


def test_holm_adjusts_step_down():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([]).size == 0


def test_with_holm_keeps_uncorrected_verdicts_beside_corrected():
    tab = pd.DataFrame({"diff": [1.0, -0.5, 0.2], "p": [0.001, 0.03, 0.04]})
    out = with_holm(tab)
    assert list(out["verdict"]) == ["wins", "loses", "wins"]
    assert list(out["verdict_holm"]) == ["wins", "ties", "ties"]


def test_seed_spread_pairs_each_training_seed():
    rows = []
    for ts, gain in ((0, 1.0), (1, 3.0)):
        for m in ("p1", "p2"):
            rows += [{"layout": "L", "agent_index": 0, "train_seed": ts, "member": m, "agent": "a", "soups": 5 + gain},
                     {"layout": "L", "agent_index": 0, "train_seed": ts, "member": m, "agent": "b", "soups": 5}]
    out = seed_spread(pd.DataFrame(rows), "a", "b").iloc[0]
    assert out["seed_diffs"] == [1.0, 3.0] and out["seed_min"] == 1.0 and out["seed_max"] == 3.0
