"""Ground-truth evaluation on a small synthetic pool: a partner's label is recovered."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mesh.agents.adaptive import AdaptiveAgent
from mesh.agents.members import MixtureAgent
from mesh.agents.ppo_agent import PPOAgent
from mesh.experiments.ground_truth import agents as gt_agents
from mesh.experiments.ground_truth import evaluation as gt_eval
from mesh.rollouts.play import play


class Fixed:
    """A policy with one action distribution whatever it sees."""

    def __init__(self, probs):
        self.p = np.asarray(probs, np.float64) / np.sum(probs)

    def probs(self, obs):
        return np.repeat(self.p[None], obs.shape[0], axis=0)


def synthetic_pool(rng):
    """Two classes: class 0 leans on moving up/right, class 1 on down/left; every style its own weights.
    Per class 3 train, 1 validation and 2 test styles, as the shipped pool."""
    records, policies = [], []
    for label, favoured in enumerate(((0, 3), (1, 2))):
        for i, split in enumerate(["train"] * 3 + ["validation"] + ["test"] * 2):
            p = rng.uniform(0.5, 1.0, 6)
            p[list(favoured)] += rng.uniform(2.0, 4.0, 2)
            records.append({"name": f"c{label}s{i}", "label": label, "split": split})
            policies.append(Fixed(p))
    return records, policies


@pytest.fixture
def pool(monkeypatch):
    records, policies = synthetic_pool(np.random.default_rng(3))
    monkeypatch.setattr(gt_agents, "load_pool", lambda layout, library=None: (records, policies))
    monkeypatch.setattr(gt_agents, "class_count", lambda layout, library=None: 2)
    monkeypatch.setattr(gt_eval, "class_count", lambda layout, library=None: 2)
    monkeypatch.setattr(gt_agents, "responses", lambda layout, train_seed=0, greedy=False, library=None:
                        [PPOAgent(Fixed(np.ones(6))), PPOAgent(Fixed(np.ones(6)))])
    return records


def test_partner_label_is_recovered_from_its_actions(pool):
    """The discounted posterior over the class models (mixtures of the training partners) names
    the class of test partners it never met."""
    res = gt_eval.identification("cramped_room", "gt-mesh-bayes", "test", n=5)
    assert res["accuracy"]["30s"] >= 0.95 and res["kappa"]["30s"] >= 0.9
    assert res["largest_label_share"] == 0.5
    assert np.asarray(res["confusion"]["30s"]).sum() == 2 * 2 * 2 * 5  # chefs x classes x partners x games


def test_shuffled_labels_are_not_recovered(pool):
    """The same partners with labels swapped between classes' test partners: the belief follows
    behaviour, so accuracy drops to chance or below (the check can fail)."""
    for r in pool:
        if r["split"] == "test" and r["name"].endswith("s4"):
            r["label"] = 1 - r["label"]
    res = gt_eval.identification("cramped_room", "gt-mesh-bayes", "test", n=5)
    assert res["accuracy"]["30s"] <= 0.6 and res["kappa"]["30s"] <= 0.2


def test_pool_partner_by_split_and_name(pool):
    test = gt_agents.pool_agent("cramped_room", "test")
    assert test.population.names == ["gt:c0s4", "gt:c0s5", "gt:c1s4", "gt:c1s5"]
    assert test.population.labels == [0, 0, 1, 1]
    one = gt_agents.pool_agent("cramped_room", name="c1s0")
    assert one.population.labels == [1]
    with pytest.raises(Exception, match="no ground-truth partner"):
        gt_agents.pool_agent("cramped_room", name="nobody")


def test_oracle_gain_pairs_each_partner_with_its_own_class_response():
    rows = []
    for member, label in (("a", 0), ("b", 0), ("c", 1)):
        for agent, soups in (("gt_br:0", 6 if label == 0 else 1), ("gt_br:1", 1 if label == 0 else 7),
                             ("gt_generalist", 4)):
            rows.append({"layout": "L", "agent_index": 0, "member": member, "label": label, "agent": agent,
                         "soups": soups, "train_seed": 0})
    tab = gt_eval.oracle_gain(pd.DataFrame(rows)).iloc[0]
    assert tab["matched_mean"] == pytest.approx((6 + 6 + 7) / 3) and tab["diff"] == pytest.approx((2 + 2 + 3) / 3)


def test_partner_table_joins_each_partners_games_in_order():
    """Per-partner recognition: every game of a partner becomes one sequence, games in order."""
    table = pd.DataFrame({"team": ["g0000", "g0000", "g0001", "g0002", "g0002"], "t": [3, 1, 0, 5, 5],
                          "player": [0, 1, 1, 1, 0], "subtask": ["a", "b", "c", "d", "e"]})
    out = gt_eval.partner_table(table, {"g0000": "p", "g0001": "q", "g0002": "p"}, horizon=10)
    assert out["team"].tolist() == ["p", "p", "p", "p", "q"]
    assert out["subtask"].tolist() == ["b", "a", "e", "d", "c"]  # game 0 (by time), then game 2 (player 0 first)
    assert out["t"].tolist() == [1, 3, 25, 25, 10]


def test_watched_adaptive_agent_plays_as_itself_and_records_its_policies():
    """The adaptation measure must not change the games it measures, and its policy shares must be
    those of the rule: with the class models told apart, each class's response takes over."""
    def agent():
        policies = [PPOAgent(Fixed([1, 1, 1, 1, 1, 1])), PPOAgent(Fixed([1, 1, 1, 5, 1, 1])),
                    PPOAgent(Fixed([1, 1, 1, 1, 1, 5]))]
        models = [MixtureAgent([Fixed([8, 1, 1, 8, 1, 1])]), MixtureAgent([Fixed([1, 8, 8, 1, 1, 1])])]
        return AdaptiveAgent(policies, models, [1, 2], threshold=0.9, seed=0)

    partner = PPOAgent(Fixed([8, 1, 1, 8, 1, 1]))  # plays like class 0
    plain = play(agent(), partner, "cramped_room", 3, seed=4, horizon=60)
    watched = gt_eval._Watched(agent())
    seen = play(watched, partner, "cramped_room", 3, seed=4, horizon=60)
    assert np.array_equal(plain.actions, seen.actions)
    share = np.stack(watched.weights).mean(axis=0)
    assert np.allclose(share.sum(axis=1), 1.0)
    assert share[:, 1].min() > 0.8 and share[:, 2].max() == 0.0  # class 0's response, never class 1's
    # the generalist is uniform (most likely action: 0 by the argmax tie rule), class 0's response favours 3
    assert np.allclose(np.stack(watched.differs).mean(axis=0), share[:, 1])


def test_holm_corrects_over_the_cells_of_every_layout_together():
    """Each layout's evaluation corrects over its two seats; the report corrects over all cells."""
    def rows(layout, ps):
        return [{"layout": layout, "agent_index": i, "diff": 0.3, "p": p, "p_holm": p, "verdict_holm": "wins"}
                for i, p in enumerate(ps)]
    results = [{"layout": "a", "oracle_gain": rows("a", [0.01, 0.02]), "comparisons": {"x vs y": rows("a", [0.001, 0.04])}},
               {"layout": "b", "oracle_gain": rows("b", [0.03, 0.5]), "comparisons": {"x vs y": rows("b", [0.2, 0.01])}}]
    gt_eval.holm_across_layouts(results)
    og = [r["p_holm"] for res in results for r in res["oracle_gain"]]
    assert og == pytest.approx([0.04, 0.06, 0.06, 0.5])  # Holm over 4 p-values: 4p, 3p, 2p (monotone), p
    assert [r["verdict_holm"] for res in results for r in res["oracle_gain"]] == ["wins", "ties", "ties", "ties"]
    cmp = [r["p_holm"] for res in results for r in res["comparisons"]["x vs y"]]
    assert cmp == pytest.approx([0.004, 0.08, 0.2, 0.03])
    assert results[0]["holm_over"] == ["a", "b"]
