"""analyze(): files written, the JSON contract, error messages, analyze_db and the module command."""

from __future__ import annotations

import json
import sys
import types

import numpy as np
import pandas as pd
import pytest

from mesh.analysis import AnalysisError
from mesh.analysis.report import analyze, analyze_db
from mesh.analysis.synthetic import make_study
from mesh.errors import MeshError

MEASURES = [
    "soups",
    "human_idle_s",
    "robot_idle_s",
    "concurrent_s",
    "functional_delay_s",
    "subjective_fluency",
]


def test_report_files_exist_and_json_is_strict(demo_report):
    out, result = demo_report
    for name in (
        "report.md",
        "anova.csv",
        "posthoc.csv",
        "preference.csv",
        "exclusions.csv",
        "descriptives.csv",
        "result.json",
    ):
        assert (out / name).stat().st_size > 0, name
    for m in MEASURES + ["preference"]:
        assert (out / "figures" / f"{m}.png").read_bytes()[:4] == b"\x89PNG"
    text = json.dumps(result, allow_nan=False)
    assert json.loads((out / "result.json").read_text()) == json.loads(text)
    report = (out / "report.md").read_text()
    assert "Greenhouse" in report and "![Orders served](figures/soups.png)" in report


def test_json_contract(demo_report, demo_tables):
    _, r = demo_report
    assert r["n_participants"] == len(demo_tables["participants"])
    assert r["n_included"] == r["n_participants"] - sum(r["exclusions"].values())
    assert set(r["exclusions"]) == {"incomplete", "low_key_presses", "out_of_design", "key_press_outlier"}
    assert all(v > 0 for k, v in r["exclusions"].items() if k != "out_of_design")  # the demo has no slots
    assert set(r["anova"]) == set(MEASURES) == set(r["posthoc"])
    for rows in r["anova"].values():
        assert [row["Source"] for row in rows] == ["layout", "agent", "layout * agent"]
        for row in rows:
            assert {"Source", "F", "p_unc", "p_GG_corr", "eps", "sphericity"} <= set(row)
            assert isinstance(row["sphericity"], bool) and 0 < row["eps"] <= 1
    for rows in r["posthoc"].values():
        assert [row["layout"] for row in rows] == r["layouts"] and all("p_corr" in row for row in rows)
    assert set(r["preference"]) == set(r["layouts"])
    assert all({"chi2", "p"} <= set(v) for v in r["preference"].values())
    assert 0.8 < r["cronbach_alpha"] <= 1
    # the demo drops one participant for a missing cell, and a few more for unanswered Likert items
    assert r["n_dropped_by_measure"]["soups"] == 1
    assert r["n_dropped_by_measure"]["subjective_fluency"] >= 1
    assert any("dropped for missing" in n for n in r["notes"])


def test_csv_tables_agree_with_the_json(demo_report):
    out, r = demo_report
    anova = pd.read_csv(out / "anova.csv")
    soups = anova[anova["measure"] == "soups"].reset_index(drop=True)
    assert np.allclose(soups["F"], [row["F"] for row in r["anova"]["soups"]])
    post = pd.read_csv(out / "posthoc.csv")
    assert len(post) == len(MEASURES) * len(r["layouts"])


def test_undefined_statistics_become_null(tmp_path):
    tables = make_study(12, None, seed=3)
    tables["rounds"] = tables["rounds"].assign(functional_delay_s=4.0)  # no variance at all
    r = analyze(tables, tmp_path, figures=False)
    fd = r["anova"]["functional_delay_s"]
    assert all(row["F"] is None for row in fd)
    assert all(row["p_corr"] is None for row in r["posthoc"]["functional_delay_s"])
    json.dumps(r, allow_nan=False)


def test_no_completed_participants_is_a_one_sentence_error(tmp_path):
    tables = make_study(5, None, seed=1)
    tables["participants"]["completed"] = False
    with pytest.raises(
        AnalysisError, match=r"^The study has no completed participants, so there is nothing to analyse\.$"
    ):
        analyze(tables, tmp_path)
    assert issubclass(AnalysisError, MeshError)


def test_missing_columns_are_named(tmp_path):
    tables = make_study(5, None, seed=1)
    tables["rounds"] = tables["rounds"].drop(columns=["q3", "soups"])
    with pytest.raises(AnalysisError, match=r"The rounds table is missing required column\(s\): soups, q3\."):
        analyze(tables, tmp_path)
    with pytest.raises(AnalysisError, match="participants table is missing"):
        analyze({"rounds": tables["rounds"]}, tmp_path)


def test_measure_missing_everywhere_and_single_agent_raise(tmp_path):
    tables = make_study(8, None, seed=1)
    tables["rounds"]["robot_idle_s"] = np.nan
    with pytest.raises(AnalysisError, match="'robot_idle_s'"):
        analyze(tables, tmp_path)
    # the same tables work when that measure is not requested
    r = analyze(tables, tmp_path, measures=("soups",), figures=False)
    assert list(r["anova"]) == ["soups"]
    one_agent = make_study(8, None, seed=1, agents=("mesh",))
    with pytest.raises(AnalysisError, match="2 layouts and 2 agents"):
        analyze(one_agent, tmp_path)


def test_everybody_excluded_names_the_rules(tmp_path):
    tables = make_study(3, None, seed=1, n_low_key_presses=3)
    with pytest.raises(AnalysisError, match="low_key_presses: 3"):
        analyze(tables, tmp_path)


def test_analyze_db_reads_the_tidy_tables_through_load_tidy(tmp_path, monkeypatch):
    seen = {}

    def load_tidy(db_url):
        seen["url"] = db_url
        return make_study(10, {"soups": 1.0}, seed=2)

    export = types.ModuleType("mesh.study.export")
    export.load_tidy = load_tidy
    monkeypatch.setitem(sys.modules, "mesh.study.export", export)
    monkeypatch.setattr("mesh.analysis.report.load_tidy", load_tidy)
    r = analyze_db("sqlite:///study.db", tmp_path, figures=False)
    assert seen["url"] == "sqlite:///study.db" and r["n_included"] == 10
    assert (tmp_path / "report.md").exists()


def test_bad_likert_values_and_repeated_preferences_are_noted(tmp_path):
    tables = make_study(10, None, seed=6)
    tables["rounds"].loc[0, "q2"] = 7
    tables["preferences"] = pd.concat(
        [tables["preferences"], tables["preferences"].iloc[[0]].assign(choice="baseline")]
    )
    r = analyze(tables, tmp_path, measures=("subjective_fluency",), figures=False)
    assert r["n_dropped_by_measure"]["subjective_fluency"] == 1
    assert any("outside 1..5" in n for n in r["notes"]) and any(
        "repeated preference" in n for n in r["notes"]
    )
    first = tables["preferences"].iloc[0]
    assert sum(r["preference"][first["layout"]]["counts"].values()) == 10
    assert all(isinstance(row["interaction_significant"], bool) for row in r["posthoc"]["subjective_fluency"])
