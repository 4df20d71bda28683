"""Statistical validation: known effects are recovered; with no effect the rejection rate stays near alpha."""

from __future__ import annotations

import pytest

from mesh.analysis.pipeline import run_analysis
from mesh.analysis.power import simulate_power
from mesh.analysis.synthetic import make_study


def _by_layout(rows):
    return rows.set_index("layout")


def test_known_agent_effects_are_recovered_with_the_right_direction():
    effects = {"soups": {"forced_coordination": 2.0}, "robot_idle_s": -5.0, "subjective_fluency": 3.0}
    res = run_analysis(
        make_study(40, effects, seed=11),
        measures=("soups", "robot_idle_s", "subjective_fluency", "human_idle_s"),
    )

    soups = res.anova["soups"].set_index("Source")
    assert soups.loc["layout * agent", "p"] < 0.01
    post = _by_layout(res.posthoc["soups"])
    assert post.loc["forced_coordination", "p_corr"] < 0.01
    assert post.loc["forced_coordination", "mean_A"] > post.loc["forced_coordination", "mean_B"] + 1.0
    assert (post.drop(index="forced_coordination")["p_corr"] > 0.05).all()

    idle = res.anova["robot_idle_s"].set_index("Source").loc["agent"]
    assert idle["p"] < 0.001 and idle["np2"] > 0.3
    idle_post = _by_layout(res.posthoc["robot_idle_s"])
    assert (idle_post["mean_A"] < idle_post["mean_B"]).all() and (idle_post["T"] < 0).all()

    subj = res.anova["subjective_fluency"].set_index("Source").loc["agent"]
    assert subj["p"] < 0.001
    assert (_by_layout(res.posthoc["subjective_fluency"])["cohen_d"] > 0).all()

    # no effect was put on human idle time
    assert res.anova["human_idle_s"].set_index("Source").loc["agent", "p"] > 0.05


def test_power_grows_with_effect_size():
    small = simulate_power(16, {"soups": {"cramped_room": 0.5}}, n_sims=40, seed=3)
    large = simulate_power(16, {"soups": {"cramped_room": 2.0}}, n_sims=40, seed=3)
    assert large["posthoc"]["cramped_room"] >= 0.75 > 0.35 >= small["posthoc"]["cramped_room"]
    assert large["posthoc"]["cramped_room"] > large["posthoc"]["counter_circuit"]


@pytest.fixture(scope="module")
def null_rates():
    return simulate_power(20, None, measure="soups", n_sims=200, alpha=0.05, seed=2026)


@pytest.mark.parametrize("source", ["agent", "layout * agent"])
def test_type_one_error_of_anova_is_near_alpha(null_rates, source):
    assert 0.02 <= null_rates["anova"][source] <= 0.09, null_rates


def test_familywise_error_of_bonferroni_posthocs_is_at_most_near_alpha(null_rates):
    assert null_rates["posthoc_any"] <= 0.09, null_rates
    assert all(rate <= 0.05 for rate in null_rates["posthoc"].values()), null_rates


def test_gg_correction_keeps_alpha_where_the_uncorrected_test_is_liberal():
    """Layout-dependent noise breaks sphericity of the interaction: the uncorrected F test rejects too
    often, the reported p (GG-corrected where Mauchly rejects) stays near alpha."""
    noise = {
        "forced_coordination": 5.0,
        "cramped_room": 0.3,
        "coordination_ring": 0.3,
        "asymmetric_advantages": 0.3,
    }
    rates = simulate_power(12, None, measure="concurrent_s", n_sims=200, seed=7, noise_by_layout=noise)
    assert rates["anova"]["layout * agent"] <= 0.09 < rates["anova_uncorrected"]["layout * agent"], rates
