"""Type coercion of exported tables, and the significance marks."""

from __future__ import annotations

import math

import pandas as pd

from mesh.analysis.figures import stars
from mesh.analysis.markdown import fmt_p
from mesh.analysis.synthetic import make_study
from mesh.analysis.tables import validate_tables


def test_database_style_types_are_coerced():
    t = make_study(4, None, seed=0, n_incomplete=1)
    participants = t["participants"].assign(completed=["1", "true", "True", "yes", "0"])
    rounds = t["rounds"].astype({"soups": str, "q1": object})
    rounds.loc[0, "q1"] = None
    out = validate_tables({"participants": participants, "rounds": rounds})
    assert out["participants"]["completed"].tolist() == [True, True, True, True, False]
    assert out["rounds"]["soups"].dtype == float and math.isnan(out["rounds"].loc[0, "q1"])
    assert (
        list(out["preferences"].columns) == ["participant", "layout", "choice"] and out["preferences"].empty
    )
    ints = validate_tables(
        {"participants": t["participants"].assign(completed=[1, 1, 0, 1, 0]), "rounds": t["rounds"]}
    )
    assert ints["participants"]["completed"].sum() == 3


def test_duplicate_participant_rows_keep_the_last():
    t = make_study(3, None, seed=0)
    dup = pd.concat([t["participants"], t["participants"].iloc[[0]].assign(completed=False)])
    out = validate_tables({"participants": dup, "rounds": t["rounds"]})["participants"]
    assert len(out) == 3 and not out.set_index("participant").loc["P0000", "completed"]


def test_significance_marks_and_p_format():
    assert [stars(p) for p in (0.0004, 0.001, 0.009, 0.049, 0.05, None, float("nan"))] == [
        "***",
        "**",
        "**",
        "*",
        "",
        "",
        "",
    ]
    assert fmt_p(0.0002) == "p<0.001" and fmt_p(0.0123) == "p=0.012" and fmt_p(None) == "p=n/a"
