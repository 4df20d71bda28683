"""The RM ANOVA against statsmodels' AnovaRM, sphericity against pingouin, post-hocs against scipy."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from scipy import stats
from statsmodels.stats.anova import AnovaRM

from mesh.analysis.anova import anova_table_numpy, cell_array, posthoc_by_layout, rm_anova2
from mesh.analysis.measures import cell_data
from mesh.analysis.sphericity import gg_corrected_p, gg_epsilon, helmert, mauchly, two_way_sphericity
from mesh.analysis.synthetic import STUDY_AGENTS, STUDY_LAYOUTS, make_study

LAYOUTS, AGENTS = list(STUDY_LAYOUTS), list(STUDY_AGENTS)


def _long(measure: str, seed: int, n: int = 24, **kw) -> pd.DataFrame:
    study = make_study(n, {"soups": {"forced_coordination": 1.0}, "concurrent_s": 2.0}, seed, **kw)
    return cell_data(study["rounds"], measure, LAYOUTS, AGENTS).long


@pytest.mark.parametrize("measure,seed", [("soups", 1), ("concurrent_s", 2), ("robot_idle_s", 3)])
@pytest.mark.parametrize("engine", ["pingouin", "numpy"])
def test_uncorrected_F_matches_statsmodels_anovarm(measure, seed, engine):
    long = _long(measure, seed)
    ours = rm_anova2(long, measure, engine=engine)
    ref = AnovaRM(long, measure, "participant", within=["layout", "agent"]).fit().anova_table
    ref = ref.loc[["layout", "agent", "layout:agent"]]
    np.testing.assert_allclose(ours["F"], ref["F Value"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(ours["ddof1"], ref["Num DF"])
    np.testing.assert_allclose(ours["ddof2"], ref["Den DF"])
    np.testing.assert_allclose(ours["p_unc"], ref["Pr > F"], rtol=1e-6, atol=1e-12)


def test_numpy_engine_equals_pingouin_engine():
    long = _long("human_idle_s", 4)
    a = rm_anova2(long, "human_idle_s")
    b = rm_anova2(long, "human_idle_s", engine="numpy")
    cols = ["SS", "ddof1", "ddof2", "F", "p_unc", "np2", "eps", "p_GG_corr"]
    np.testing.assert_allclose(a[cols].to_numpy(float), b[cols].to_numpy(float), rtol=1e-9)


def test_helmert_is_orthonormal_contrast():
    c = helmert(5)
    np.testing.assert_allclose(c.T @ c, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(c.sum(axis=0), 0, atol=1e-12)


def test_epsilon_and_mauchly_match_pingouin_oneway_for_each_effect():
    """Main effect of layout: subject means over agents; interaction: layout-wise agent differences."""
    long = _long("soups", 5, noise_by_layout={"forced_coordination": 3.0})
    ours = rm_anova2(long, "soups").set_index("Source")
    cells, _, _ = cell_array(long, "soups")
    for source, wide in (("layout", cells.mean(axis=2)), ("layout * agent", cells[:, :, 0] - cells[:, :, 1])):
        wide = pd.DataFrame(wide)
        assert ours.loc[source, "eps"] == pytest.approx(pg.epsilon(wide), rel=1e-9)
        _, W, _, _, p = pg.sphericity(wide)
        assert ours.loc[source, "W_spher"] == pytest.approx(W, rel=1e-9)
        # pingouin's second-order term uses the number of columns of the data it is given, ours the
        # number of design cells (as R): the first-order chi-square p agrees closely.
        assert ours.loc[source, "p_spher"] == pytest.approx(p, rel=0.05, abs=1e-4)
    assert ours.loc["agent", "eps"] == 1.0 and bool(ours.loc["agent", "sphericity"])


def test_sphericity_columns_match_pingouin_two_way_when_available():
    long = _long("concurrent_s", 6, noise_by_layout={"cramped_room": 2.5})
    pgt = pg.rm_anova(data=long, dv="concurrent_s", within=["layout", "agent"], subject="participant")
    pgt = pgt.rename(columns=lambda c: c.replace("-", "_"))
    if not {"eps", "p_spher"} <= set(pgt.columns) or pgt["p_spher"].isna().any():
        pytest.skip("this pingouin reports sphericity for the two-way design only in some cases")
    ours = rm_anova2(long, "concurrent_s")
    np.testing.assert_allclose(ours["eps"], pgt["eps"], rtol=1e-9)
    np.testing.assert_allclose(ours["p_spher"], pgt["p_spher"], rtol=1e-9)
    np.testing.assert_allclose(ours["p_GG_corr"], pgt["p_GG_corr"], rtol=1e-9)


def test_violated_sphericity_reports_greenhouse_geisser_p():
    long = _long("soups", 8, n=40, noise_by_layout={"forced_coordination": 6.0, "cramped_room": 0.3})
    row = rm_anova2(long, "soups").set_index("Source").loc["layout * agent"]
    assert not row["sphericity"] and row["p_spher"] < 0.05
    assert row["eps"] < 0.8
    assert row["p"] == row["p_GG_corr"] != row["p_unc"]
    assert row["p_GG_corr"] == pytest.approx(stats.f.sf(row["F"], 4 * row["eps"], 156 * row["eps"]))
    assert row["ddof2_GG"] == pytest.approx(156 * row["eps"])


def test_too_few_subjects_for_mauchly_applies_the_correction():
    cells = np.random.default_rng(1).normal(size=(3, 5, 2))  # 2 residual df < 4 contrasts
    long = pd.DataFrame(
        [(s, LAYOUTS[i], AGENTS[j], cells[s, i, j]) for s in range(3) for i in range(5) for j in range(2)],
        columns=["participant", "layout", "agent", "y"],
    )
    row = rm_anova2(long, "y").set_index("Source").loc["layout"]
    assert np.isnan(row["p_spher"]) and not row["sphericity"] and row["p"] == row["p_GG_corr"]


def test_gg_correction_is_conservative_for_large_F():
    assert gg_corrected_p(5.0, 4, 156, 0.5) > stats.f.sf(5.0, 4, 156)
    assert gg_corrected_p(5.0, 4, 156, 1.0) == pytest.approx(stats.f.sf(5.0, 4, 156))


def test_gg_epsilon_is_one_for_spherical_and_lower_bound_for_rank_one():
    assert gg_epsilon(np.eye(4) * 2.5) == pytest.approx(1.0)
    v = np.array([[1.0, 2.0, 3.0, 4.0]])
    assert gg_epsilon(v.T @ v) == pytest.approx(1 / 4)
    assert mauchly(np.eye(4), 30, 10).p == pytest.approx(1.0)


def test_posthoc_is_paired_t_with_bonferroni_over_layouts():
    long = _long("soups", 9)
    post = posthoc_by_layout(long, "soups").set_index("layout")
    assert list(post.index) == LAYOUTS
    for layout in LAYOUTS:
        sub = long[long["layout"] == layout].pivot(index="participant", columns="agent", values="soups")
        t, p = stats.ttest_rel(sub["mesh"], sub["baseline"])
        assert post.loc[layout, "T"] == pytest.approx(t)
        assert post.loc[layout, "p_corr"] == pytest.approx(min(1.0, 5 * p))
        assert np.sign(post.loc[layout, "cohen_d"]) == np.sign(t)


def test_posthoc_undefined_when_differences_are_constant():
    long = _long("soups", 10)
    long.loc[long["agent"] == "baseline", "soups"] = long.loc[long["agent"] == "mesh", "soups"].to_numpy() - 1
    post = posthoc_by_layout(long, "soups")
    assert post["p_corr"].isna().all() and (post["mean_A"] - post["mean_B"]).round(9).eq(1).all()


def test_numpy_table_has_expected_degrees_of_freedom():
    cells = np.random.default_rng(0).normal(size=(12, 5, 2))
    t = anova_table_numpy(cells)
    assert t["ddof1"].tolist() == [4, 1, 4] and t["ddof2"].tolist() == [44, 11, 44]


def test_mauchly_rejects_at_about_alpha_under_sphericity_and_often_when_broken():
    rng = np.random.default_rng(12)
    scale = np.array([1.0, 1.0, 1.0, 1.0, 4.0])[None, :, None]
    null = {"A": 0, "A*B": 0}
    broken = 0
    for _ in range(300):
        s = two_way_sphericity(rng.normal(size=(26, 5, 2)))
        for key in null:
            null[key] += not s[key].spherical
        broken += not two_way_sphericity(rng.normal(size=(26, 5, 2)) * scale)["A*B"].spherical
    assert all(0.02 <= v / 300 <= 0.09 for v in null.values()), null
    assert broken / 300 > 0.9


def test_posthoc_matches_pingouin_pairwise_tests_within_layout():
    long = _long("concurrent_s", 13)
    ref = pg.pairwise_tests(
        data=long, dv="concurrent_s", within=["layout", "agent"], subject="participant", padjust="bonf"
    ).rename(columns=lambda c: c.replace("-", "_"))
    ref = ref[ref["Contrast"] == "layout * agent"].set_index("layout")
    ours = posthoc_by_layout(long, "concurrent_s").set_index("layout")
    for layout in LAYOUTS:
        assert abs(ours.loc[layout, "T"]) == pytest.approx(abs(ref.loc[layout, "T"]))
        assert ours.loc[layout, "p_corr"] == pytest.approx(ref.loc[layout, "p_corr"])
