"""Experiment runners: per-game tables, Welch tests, strategy identification and cross-play."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from scipy import stats

from mesh.agents import registry
from mesh.env.agent import Agent
from mesh.evaluate import experiments


class Biased(Agent):
    """A stand-in strategy policy / partner: prefers action ``a`` (p = 0.7) from either position."""

    def __init__(self, a: int, seed=None):
        super().__init__(seed)
        self.a = a

    def action_probs(self, state, obs):
        probs = np.full((state.n, 6), 0.06)
        probs[:, self.a] = 0.7
        return probs


@pytest.fixture
def fake_library(monkeypatch):
    """strategy:<k> and bc:<k> prefer action k (k = 0, 1, 2): partner k is best predicted by policy k."""
    # Every module that binds `strategy_count` by name is imported before the patch, so none keeps the stub.
    for name in ("mesh.agents.adaptive", "mesh.experiments.ground_truth.agents",
                 "mesh.experiments.reproduce.evaluations", "mesh.experiments.select_adaptive"):
        importlib.import_module(name)
    saved = dict(registry._FACTORIES)
    registry.register("strategy", lambda layout, arg=None, seed=None, **kw: Biased(int(arg), seed))
    registry.register("bc", lambda layout, arg=None, seed=None, **kw: Biased(int(arg), seed))
    monkeypatch.setattr("mesh.agents.moe.strategy_count", lambda layout, protocol="train", library=None: 3)
    monkeypatch.setattr("mesh.evaluate.experiments.strategy_count", lambda layout, protocol="train": 3)
    yield
    registry._FACTORIES.clear()
    registry._FACTORIES.update(saved)


def test_per_game_and_welch_find_a_real_difference():
    df_a = experiments.per_game("greedy", "greedy", "cramped_room", games=8, seed=0, agent_index=0, horizon=200)
    df_b = experiments.per_game("random", "greedy", "cramped_room", games=8, seed=0, agent_index=0, horizon=200)
    assert len(df_a) == 8 and {"soups", "human_idle_s", "concurrent_s"} <= set(df_a.columns)
    import pandas as pd

    tab = experiments.welch_table(pd.concat([df_a, df_b]), "greedy", "random")
    row = tab.iloc[0]
    assert row["greedy_mean"] > row["random_mean"] and row["p"] < 0.05


def test_identification_recognises_the_partners_strategy(fake_library):
    out = experiments.identification("cramped_room", games=6, horizon=200, checkpoints_s=(15.0, 30.0))
    assert out["k"] == 3
    m = np.array(out["confusion"]["30s"])
    assert m.sum() == 3 * 2 * 6 and np.trace(m) == m.sum()
    assert out["accuracy"]["30s"] == 1.0
    assert all(t is not None and t < 15 for t in out["time_to_identify_s"])


def test_identification_on_the_shipped_library_counts_every_game():
    from mesh.agents.library import load
    from mesh.agents.moe import strategy_count
    from mesh.rollouts.play import play

    games, horizon = 3, 200
    out = experiments.identification("cramped_room", games=games, horizon=horizon, checkpoints_s=(15.0, 30.0))
    k = strategy_count("cramped_room")
    assert out["k"] == k == 2 and out["games_per_position"] == games
    for c in ("15s", "30s"):
        m = np.array(out["confusion"][c])
        assert (m.sum(axis=1) == 2 * games).all()  # every game of both positions, once per true strategy
        assert out["accuracy"][c] == np.trace(m) / m.sum()
    # the 30 s column of strategy 0's partner, played again by hand with the same seeds
    guesses = []
    for idx in (0, 1):
        moe = load("mesh", "cramped_room", seed=0)
        play(moe, load("bc:0", "cramped_room", seed=1), "cramped_room", games, seed=idx, agent_index=idx,
             horizon=horizon)
        guesses += list(moe.belief_trace()[200].argmax(axis=1))
    assert out["confusion"]["30s"][0] == np.bincount(guesses, minlength=k).tolist()
    for t, never in zip(out["time_to_identify_s"], out["never_identified"], strict=True):
        assert (t is None) == (never == 2 * games)
        assert t is None or 0 < t <= horizon * experiments.STEP_S


def test_crossplay_on_the_shipped_library_matches_the_games():
    games, horizon = 2, 200
    out = experiments.crossplay("cramped_room", games=games, horizon=horizon)
    k = out["k"]
    mean = np.array(out["soups_mean"])
    assert k == 2 and mean.shape == (k, k) and out["games_per_position"] == games
    # each cell is the mean soups of the games strategy:i plays with bc:j, both positions
    i, j = 1, 0
    soups = np.concatenate([experiments.per_game(f"strategy:{i}", f"bc:{j}", "cramped_room", games, 0, idx,
                                                 horizon=horizon)["soups"].to_numpy() for idx in (0, 1)])
    assert mean[i, j] == round(float(soups.mean()), 4)
    assert (mean >= 0).all() and mean.max() > 0  # trained policies serve soups with the human models
    assert out["response"] == mean.argmax(axis=0).tolist()
    assert out["matched_is_best"] == [out["response"][j] == j for j in range(k)]


def test_whole_game_likelihood_tells_the_bc_partners_apart():
    from mesh.evaluate.experiments import likelihood_identification

    r = likelihood_identification("cramped_room", games=6)
    assert np.asarray(r["confusion"]["bc"]).sum() == r["k"] * 2 * 6
    assert r["accuracy"]["bc"] >= 0.8  # the BC models of the strategies differ enough over 400 steps


def test_paired_population_table_pairs_by_member():
    import pandas as pd

    from mesh.evaluate.experiments import paired_population_table, paired_verdict

    rows = []
    for m, (x, y) in enumerate([(3, 1), (4, 2), (5, 4), (2, 2)]):
        for g in range(2):
            rows += [{"layout": "a", "agent_index": 0, "member": f"t{m}:0", "agent": "mesh", "soups": x + g},
                     {"layout": "a", "agent_index": 0, "member": f"t{m}:0", "agent": "baseline", "soups": y + g}]
    tab = paired_population_table(pd.DataFrame(rows), "mesh", "baseline")
    r = tab.iloc[0]
    d = np.array([2.0, 2.0, 1.0, 0.0])
    assert (r["members"], r["games_per_member"]) == (4, 2)
    assert r["diff"] == pytest.approx(d.mean())
    half = stats.t.ppf(0.975, 3) * d.std(ddof=1) / 2
    assert (r["ci_low"], r["ci_high"]) == pytest.approx((d.mean() - half, d.mean() + half))
    assert r["p"] == pytest.approx(stats.ttest_rel([3.5, 4.5, 5.5, 2.5], [1.5, 2.5, 4.5, 2.5]).pvalue)
    assert (r["members_better"], r["members_worse"]) == (3, 0)
    assert paired_verdict(r) == ("wins" if r["ci_low"] > 0 else "ties")
