"""The synthetic study generator follows the tidy-table contract and its knobs."""

from __future__ import annotations

import pandas as pd
import pytest

from mesh.analysis import AnalysisError
from mesh.analysis.synthetic import make_study
from mesh.analysis.tables import REQUIRED_COLUMNS


def test_tables_follow_the_contract_and_design():
    t = make_study(6, {"soups": 1.0}, seed=0, n_incomplete=2)
    for name, cols in REQUIRED_COLUMNS.items():
        assert set(cols) <= set(t[name].columns), name
    r = t["rounds"]
    done = r[r["participant"].isin(t["participants"].loc[t["participants"]["completed"], "participant"])]
    assert done.groupby("participant").size().eq(10).all()
    assert not done.duplicated(["participant", "layout", "agent"]).any()
    assert done.groupby("participant")["round_index"].apply(lambda s: sorted(s) == list(range(10))).all()
    assert r[["q1", "q2", "q3", "q4"]].stack().between(1, 5).all()
    assert (r["soups"] >= 0).all() and r["concurrent_s"].between(0, 60).all()
    dropouts = t["participants"].loc[~t["participants"]["completed"], "participant"]
    assert (r[r["participant"].isin(dropouts)].groupby("participant").size() < 10).all()
    assert t["preferences"].groupby("participant").size().reindex(dropouts, fill_value=0).lt(5).all()


def test_seed_determinism_and_effect_direction():
    a = make_study(50, {"soups": {"cramped_room": 3.0}}, seed=4)
    b = make_study(50, {"soups": {"cramped_room": 3.0}}, seed=4)
    pd.testing.assert_frame_equal(a["rounds"], b["rounds"])
    means = a["rounds"].groupby(["layout", "agent"])["soups"].mean()
    assert means["cramped_room", "mesh"] - means["cramped_room", "baseline"] > 2.0
    assert abs(means["counter_circuit", "mesh"] - means["counter_circuit", "baseline"]) < 1.0


def test_preference_probability_and_missing_answers():
    t = make_study(400, {"preference": {"forced_coordination": 0.9}}, seed=1, missing_q_rate=0.5)
    p = t["preferences"]
    share = (p.loc[p["layout"] == "forced_coordination", "choice"] == "mesh").mean()
    assert 0.85 < share < 0.95
    other = (p.loc[p["layout"] == "cramped_room", "choice"] == "mesh").mean()
    assert 0.43 < other < 0.57  # layouts without a preference effect split evenly
    assert 0.45 < t["rounds"]["q1"].isna().mean() < 0.55


def test_unknown_effect_key_is_rejected():
    with pytest.raises(AnalysisError, match="Unknown effect key"):
        make_study(3, {"score": 1.0})
