"""The analysis options: GG rule, Mauchly approximation, key-press statistic, printed η², validation."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from scipy import stats

from mesh.analysis import AnalysisError
from mesh.analysis.anova import cell_array, rm_anova2
from mesh.analysis.exclusions import apply_exclusions
from mesh.analysis.measures import cell_data
from mesh.analysis.options import AnalysisOptions
from mesh.analysis.pipeline import resolve_options
from mesh.analysis.report import analyze
from mesh.analysis.synthetic import STUDY_AGENTS, STUDY_LAYOUTS, make_study

LAYOUTS, AGENTS = list(STUDY_LAYOUTS), list(STUDY_AGENTS)


def _long(measure: str = "concurrent_s", seed: int = 3, n: int = 14) -> pd.DataFrame:
    study = make_study(n, {"concurrent_s": 2.0}, seed, noise_by_layout={"cramped_room": 3.0})
    return cell_data(study["rounds"], measure, LAYOUTS, AGENTS).long


def test_gg_rule_always_never_and_when_mauchly_rejects():
    long = _long()
    auto = rm_anova2(long, "concurrent_s")
    always = rm_anova2(long, "concurrent_s", gg="always")
    never = rm_anova2(long, "concurrent_s", gg="never")
    np.testing.assert_array_equal(auto["gg_applied"], ~auto["sphericity"])
    assert always["gg_applied"].all() and not never["gg_applied"].any()
    np.testing.assert_allclose(always["p"], always["p_GG_corr"])
    np.testing.assert_allclose(never["p"], never["p_unc"])
    np.testing.assert_allclose(auto["p"], np.where(auto["sphericity"], auto["p_unc"], auto["p_GG_corr"]))
    # with eps < 1 and a clearly significant F, the corrected p is larger
    big = (always["eps"] < 1) & (always["F"] > 3)
    assert big.any() and (always.loc[big, "p"] > never.loc[big, "p"]).all()


def test_first_order_mauchly_is_the_plain_chi_square_of_pingouins_statistic():
    long = _long()
    ours = rm_anova2(long, "concurrent_s", mauchly="first-order").set_index("Source")
    second = rm_anova2(long, "concurrent_s").set_index("Source")
    cells, _, _ = cell_array(long, "concurrent_s")
    wide = pd.DataFrame(cells.mean(axis=2))  # the layout main effect on subject means
    _, _, chi2, dof, _ = pg.sphericity(wide)
    assert ours.loc["layout", "p_spher"] == pytest.approx(stats.chi2.sf(chi2, dof), rel=1e-9)
    assert ours.loc["layout", "p_spher"] != pytest.approx(second.loc["layout", "p_spher"], rel=1e-6)
    assert ours.loc["agent", "p_spher"] == 1.0  # one df: always spherical


def test_key_press_rule_on_total_flags_a_participant_with_a_missing_round_that_the_mean_keeps():
    # 24 people with ~100 presses in each of 10 rounds; one played only 3 rounds at the same rate
    ids = [f"p{i:02d}" for i in range(25)]
    rng = np.random.default_rng(0)
    rows = [
        {"participant": pid, "key_presses": float(100 + rng.integers(-5, 6))}
        for pid in ids[:-1]
        for _ in range(10)
    ] + [{"participant": ids[-1], "key_presses": 100.0} for _ in range(3)]
    rounds = pd.DataFrame(rows)
    parts = pd.DataFrame({"participant": ids, "completed": True})
    mean_rule = apply_exclusions(parts, rounds)
    total_rule = apply_exclusions(parts, rounds, key_press_stat="total")
    assert mean_rule.counts["key_press_outlier"] == 0
    assert total_rule.counts["key_press_outlier"] == 1 and ids[-1] not in total_rule.included
    assert total_rule.table.set_index("participant").loc[ids[-1], "total_key_presses"] == 300


def test_options_are_validated_and_overridable():
    with pytest.raises(AnalysisError, match="gg='sometimes'"):
        AnalysisOptions(gg="sometimes")
    with pytest.raises(AnalysisError, match="alpha"):
        AnalysisOptions(alpha=1.5)
    with pytest.raises(AnalysisError, match="Unknown analysis option"):
        resolve_options(None, colour="red")
    assert resolve_options(AnalysisOptions(gg="always"), alpha=0.01) == AnalysisOptions(
        gg="always", alpha=0.01
    )


def test_report_lists_the_options_and_prints_the_chosen_eta(tmp_path):
    tables = make_study(16, {"soups": 1.0}, 5)
    res = analyze(
        tables, tmp_path, figures=False, gg="always", eta_squared="generalized", key_press_stat="total"
    )
    text = (tmp_path / "report.md").read_text()
    assert res["options"]["gg"] == "always" and res["options"]["key_press_stat"] == "total"
    assert "`gg=always`" in text and "√(total key presses over all rounds)" in text
    assert "η²G=" in text and "η²p=" not in text
    soups = res["anova"]["soups"]
    assert all(row["gg_applied"] for row in soups)
    ng2 = f"η²G={soups[1]['ng2']:.3f}"
    assert ng2 in text


def test_study_analyze_rejects_a_bad_option_value_and_an_unknown_flag_with_exit_2(tmp_path):
    base = [sys.executable, "-m", "mesh", "study", "analyze", "--db", f"sqlite:///{tmp_path}/none.db"]
    bad = subprocess.run([*base, "--gg", "sometimes"], capture_output=True, text=True)
    lines = bad.stderr.strip().splitlines()
    assert bad.returncode == 2 and lines[-1] == ("error: Invalid value for '--gg': 'sometimes' is not one of mauchly, "
                                                 "always, never. Try 'mesh study analyze --help' for help.")
    # On a slow machine the command's loading may report progress first (a line every 10 s), nothing else.
    assert all(re.fullmatch(r".+:( \d+/\d+)? after \d+ s", line) for line in lines[:-1]), lines
    unknown = subprocess.run([*base, "--no-such-flag"], capture_output=True, text=True)
    assert (
        unknown.returncode == 2 and "Traceback" not in unknown.stderr and "No such option" in unknown.stderr
    )
