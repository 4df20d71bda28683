"""Effect sizes: η² of three kinds against pingouin and by hand, d_av and its interval's coverage."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pingouin as pg
import pytest

from mesh.analysis.anova import posthoc_cells, rm_anova2
from mesh.analysis.effects import d_av, d_av_ci, eta_squared, sums_of_squares
from mesh.analysis.measures import cell_data
from mesh.analysis.synthetic import STUDY_AGENTS, STUDY_LAYOUTS, make_study

LAYOUTS, AGENTS = list(STUDY_LAYOUTS), list(STUDY_AGENTS)


def _long(measure: str, seed: int, n: int = 24) -> pd.DataFrame:
    study = make_study(n, {"soups": {"forced_coordination": 1.0}, "concurrent_s": 2.0}, seed)
    return cell_data(study["rounds"], measure, LAYOUTS, AGENTS).long


@pytest.mark.parametrize("measure,seed", [("soups", 1), ("concurrent_s", 2)])
@pytest.mark.parametrize("kind", ["n2", "np2", "ng2"])
def test_eta_squared_of_every_kind_matches_pingouin(measure, seed, kind):
    long = _long(measure, seed)
    ours = rm_anova2(long, measure)
    try:
        ref = pg.rm_anova(
            data=long, dv=measure, within=["layout", "agent"], subject="participant", effsize=kind
        )
    except (ValueError, AssertionError):
        pytest.skip(f"this pingouin has no two-way {kind}")
    np.testing.assert_allclose(ours[kind], ref[kind], rtol=1e-9)


def test_eta_squared_by_hand_on_a_small_array():
    # 3 subjects x 2 x 2; the sums of squares written out from their definitions
    cells = np.array([[[1.0, 2.0], [3.0, 6.0]], [[2.0, 2.0], [4.0, 7.0]], [[0.0, 3.0], [5.0, 5.0]]])
    y = cells
    mu = y.mean()
    ss_total = ((y - mu) ** 2).sum()
    ss_a = 3 * 2 * ((y.mean(axis=(0, 2)) - mu) ** 2).sum()
    ss_s = 2 * 2 * ((y.mean(axis=(1, 2)) - mu) ** 2).sum()
    # error of A: subject x A interaction
    sa = y.mean(axis=2)
    ss_as = 2 * ((sa - sa.mean(axis=1, keepdims=True) - sa.mean(axis=0, keepdims=True) + mu) ** 2).sum()
    ss = sums_of_squares(cells)
    assert (
        ss["A"] == pytest.approx(ss_a) and ss["S"] == pytest.approx(ss_s) and ss["AS"] == pytest.approx(ss_as)
    )
    parts = sum(ss[k] for k in ("A", "B", "AB", "S", "AS", "BS", "ABS"))
    assert parts == pytest.approx(ss_total)  # the decomposition is complete
    eta = eta_squared(cells)
    errors = ss["S"] + ss["AS"] + ss["BS"] + ss["ABS"]
    assert eta.loc[0, "n2"] == pytest.approx(ss_a / ss_total)
    assert eta.loc[0, "np2"] == pytest.approx(ss_a / (ss_a + ss_as))
    assert eta.loc[0, "ng2"] == pytest.approx(ss_a / (ss_a + errors))


def test_eta_squared_kinds_are_ordered_classical_generalized_partial():
    for seed in range(3):
        aov = rm_anova2(_long("robot_idle_s", seed), "robot_idle_s", engine="numpy")
        assert (aov["n2"] <= aov["ng2"] + 1e-12).all() and (aov["ng2"] <= aov["np2"] + 1e-12).all()


def test_partial_eta_squared_is_the_papers():
    # the paper: agent F(1,124)=23.285 with eta^2=0.158, which is F*d1/(F*d1+d2) = partial eta^2
    F, d1, d2 = 23.285, 1, 124
    assert F * d1 / (F * d1 + d2) == pytest.approx(0.158, abs=5e-4)
    aov = rm_anova2(_long("soups", 5), "soups")
    np.testing.assert_allclose(aov["np2"], aov["F"] * aov["ddof1"] / (aov["F"] * aov["ddof1"] + aov["ddof2"]))


def test_d_av_equals_pingouin_paired_cohen():
    rng = np.random.default_rng(3)
    x = rng.normal(size=30)
    y = 0.5 * x + rng.normal(size=30) - 0.4
    assert d_av(x, y) == pytest.approx(pg.compute_effsize(x, y, paired=True, eftype="cohen"), rel=1e-12)


def test_d_av_interval_has_its_nominal_coverage():
    rng = np.random.default_rng(2026)
    n, r, delta, reps = 20, 0.6, 0.5, 600
    hits = 0
    for _ in range(reps):
        z = rng.multivariate_normal([delta, 0.0], [[1.0, r], [r, 1.0]], size=n)
        lo, hi = d_av_ci(z[:, 0], z[:, 1])
        assert lo < d_av(z[:, 0], z[:, 1]) < hi
        hits += lo <= delta <= hi
    assert 0.92 <= hits / reps <= 0.98, hits / reps


def test_d_av_interval_narrows_with_n_and_is_undefined_for_constant_differences():
    rng = np.random.default_rng(4)
    x = rng.normal(size=200)
    y = x + rng.normal(size=200) - 0.3
    small = np.subtract(*d_av_ci(x[:20], y[:20])[::-1])
    large = np.subtract(*d_av_ci(x, y)[::-1])
    assert large < small / 2
    assert all(np.isnan(d_av_ci(x, x + 1.0)))


def test_posthoc_rows_carry_the_interval_when_asked():
    long = _long("concurrent_s", 6)
    study_cells = long.pivot_table(index="participant", columns=["layout", "agent"], values="concurrent_s")
    cells = study_cells.to_numpy().reshape(len(study_cells), len(LAYOUTS), len(AGENTS))
    layouts = list(dict.fromkeys(study_cells.columns.get_level_values(0)))
    agents = list(dict.fromkeys(study_cells.columns.get_level_values(1)))
    plain = posthoc_cells(cells, layouts, agents)
    with_ci = posthoc_cells(cells, layouts, agents, 0.95)
    assert "cohen_d_ci_low" not in plain
    assert (with_ci["cohen_d_ci_low"] < with_ci["cohen_d"]).all()
    assert (with_ci["cohen_d"] < with_ci["cohen_d_ci_high"]).all()
    i = 2
    x, y = cells[:, i, 0], cells[:, i, 1]
    assert with_ci.loc[i, "cohen_d_ci_low"] == pytest.approx(d_av_ci(x, y)[0])
