"""The MoE agent (the paper's Algorithm 2): belief updates, ill-defined cases, batching."""

from __future__ import annotations

import numpy as np
import pytest

from mesh.agents.moe import MoEAgent, weights_from_mismatch
from mesh.env import Engine, featurize
from mesh.env.agent import Agent


class FixedPolicy(Agent):
    """Puts probability ``p`` on one action for the chef at index 0 and on another at index 1."""

    def __init__(self, a_robot: int, a_human: int, p: float = 0.8):
        super().__init__()
        self.a = (a_robot, a_human)
        self.p = p

    def action_probs(self, state, obs):
        probs = np.full((state.n, 6), (1 - self.p) / 5)
        probs[np.arange(state.n), np.array(self.a)[self.index]] = self.p
        return probs


def play(moe, partner_actions, n=3, robot_index=0, layout="cramped_room"):
    eng = Engine(layout)
    s = eng.reset(n)
    moe.reset(eng.layout, robot_index, n=n)
    acts = []
    for a_h in partner_actions:
        obs = featurize(eng.layout, s)
        a_r = moe.act(s, obs)
        joint = np.zeros((n, 2), np.int64)
        joint[np.arange(n), moe.index] = a_r
        joint[np.arange(n), 1 - moe.index] = a_h
        res = eng.step(s, joint)
        moe.observe(joint, res)
        acts.append(a_r)
    return np.array(acts)


def test_belief_moves_to_the_expert_that_predicts_the_partner():
    # expert 0 predicts the partner plays 'up' (0); expert 1 predicts 'interact' (5)
    experts = [FixedPolicy(a_robot=1, a_human=0), FixedPolicy(a_robot=2, a_human=5)]
    moe = MoEAgent(experts, gamma=0.9)
    acts = play(moe, [5] * 20)
    w = moe.beliefs()
    assert np.allclose(w[:, 1], 1.0) and np.allclose(w[:, 0], 0.0)
    # after the first update the mixture's argmax is expert 1's robot action
    assert (acts[1:] == 2).all()
    trace = moe.belief_trace()
    assert trace.shape == (21, 3, 2) and np.allclose(trace[0], 0.5)


def test_discounting_lets_the_belief_shift_back():
    experts = [FixedPolicy(1, 0), FixedPolicy(2, 5), FixedPolicy(3, 3)]
    moe = MoEAgent(experts, gamma=0.5)
    play(moe, [5] * 10 + [0] * 10)
    w = moe.beliefs()
    assert w[0, 0] > w[0, 1] and w[0, 0] > w[0, 2]
    moe_long = MoEAgent([FixedPolicy(1, 0), FixedPolicy(2, 5), FixedPolicy(3, 3)], gamma=1.0)
    play(moe_long, [5] * 10 + [0] * 10)
    # with full memory the two histories balance: experts 0 and 1 tie
    assert np.isclose(moe_long.beliefs()[0, 0], moe_long.beliefs()[0, 1])


def test_observe_updates_mismatch_and_weights_as_worked_by_hand():
    # Expert A predicts the partner plays 'up' (p 0.8, every other action 0.04); expert B predicts
    # 'interact' (p 0.5, others 0.1). gamma 0.5; the partner plays interact, interact, up.
    #   step 1: mismatch A = 0.8 - 0.04 = 0.76, B = 0.5 - 0.5 = 0   -> d = [0.76, 0]    -> w = [0, 1]
    #   step 2: d = 0.5 * [0.76, 0] + [0.76, 0] = [1.14, 0]             -> w = [0, 1]
    #   step 3: mismatch A = 0, B = 0.5 - 0.1 = 0.4; d = [0.57, 0.4]; d~ = d / 0.97, w = (1 - d~) / 1
    #           = [0.4, 0.57] / 0.97 = [0.41237..., 0.58762...]
    moe = MoEAgent([FixedPolicy(a_robot=1, a_human=0, p=0.8), FixedPolicy(a_robot=2, a_human=5, p=0.5)], gamma=0.5)
    expected_d = [[0.76, 0.0], [1.14, 0.0], [0.57, 0.4]]
    expected_w = [[0.0, 1.0], [0.0, 1.0], [0.4 / 0.97, 0.57 / 0.97]]
    eng = Engine("cramped_room")
    s = eng.reset(1)
    moe.reset(eng.layout, 0, n=1)
    for a_h, d, w in zip([5, 5, 0], expected_d, expected_w, strict=True):
        a_r = moe.act(s, featurize(eng.layout, s))
        joint = np.array([[a_r[0], a_h]])
        moe.observe(joint, eng.step(s, joint))
        np.testing.assert_allclose(moe.d[0], d, atol=1e-12)
        np.testing.assert_allclose(moe.beliefs()[0], w, atol=1e-12)
    np.testing.assert_allclose(moe.beliefs()[0], [0.41237113, 0.58762887], atol=1e-8)


class Scripted(Agent):
    """Action probabilities read from a table, one row per call, for every chef: a state-free expert."""

    def __init__(self, table: np.ndarray):
        super().__init__()
        self.table = table
        self.calls = 0

    def action_probs(self, state, obs):
        row = self.table[self.calls // 2]  # the MoE asks twice per step: robot seat, then partner seat
        self.calls += 1
        return np.repeat(row[None], state.n, axis=0)


def test_observe_keeps_the_discounted_sum_over_many_steps():
    # three experts with random predictions, a random partner: after T steps of the real agent,
    # d_k = sum_j gamma^(T-1-j) [max_a pi_k(a|s_j) - pi_k(a_H_j|s_j)] and w follows Algorithm 2
    rng = np.random.default_rng(0)
    steps, gamma = 12, 0.8
    tables = [rng.dirichlet(np.ones(6), size=steps) for _ in range(3)]
    partner = rng.integers(0, 6, steps)
    moe = MoEAgent([Scripted(t) for t in tables], gamma=gamma)
    eng = Engine("cramped_room")
    s = eng.reset(1)
    moe.reset(eng.layout, 1, n=1)  # the robot is chef 2, the partner chef 1
    for t in range(steps):
        a_r = moe.act(s, featurize(eng.layout, s))
        joint = np.array([[partner[t], a_r[0]]])
        moe.observe(joint, eng.step(s, joint))
    terms = np.array([[tab[j].max() - tab[j][partner[j]] for tab in tables] for j in range(steps)])
    direct = sum(gamma ** (steps - 1 - j) * terms[j] for j in range(steps))
    np.testing.assert_allclose(moe.d[0], direct, rtol=1e-12)
    dt = direct / direct.sum()
    np.testing.assert_allclose(moe.beliefs()[0], (1 - dt) / (1 - dt).sum(), rtol=1e-12)
    assert moe.belief_trace().shape == (steps + 1, 1, 3)


def test_ill_defined_cases_have_documented_rules():
    assert np.allclose(weights_from_mismatch(np.zeros((2, 3))), 1 / 3)
    assert np.allclose(weights_from_mismatch(np.array([[0.7]])), 1.0)
    # one expert predicts perfectly (d=0), the other not: the perfect one gets all the weight
    assert np.allclose(weights_from_mismatch(np.array([[0.0, 2.0]])), [[1.0, 0.0]])
    moe = MoEAgent([FixedPolicy(1, 0)])
    play(moe, [3] * 5)
    assert np.allclose(moe.beliefs(), 1.0)
    with pytest.raises(ValueError):
        MoEAgent([])


def test_games_of_a_batch_adapt_independently_and_both_positions_work():
    experts = [FixedPolicy(1, 0), FixedPolicy(2, 5)]
    moe = MoEAgent(experts, gamma=0.9)
    # FixedPolicy(a0, a1) predicts chef 0 plays a0 and chef 1 plays a1. Game 0 (robot 0): the partner is
    # chef 1 and plays 0 like expert 0; game 1 (robot 1): the partner is chef 0 and plays 2 like expert 1;
    # game 2 (robot 1): the partner plays 1 like expert 0.
    partner = np.array([[0, 2, 1]] * 15)
    play(moe, list(partner), robot_index=np.array([0, 1, 1]))
    w = moe.beliefs()
    assert w[0, 0] > 0.99 and w[1, 1] > 0.99 and w[2, 0] > 0.99


def test_sampling_rule_draws_from_the_mixture():
    moe = MoEAgent([FixedPolicy(1, 0, p=1.0), FixedPolicy(2, 5, p=1.0)], action_rule="sample", seed=0)
    acts = play(moe, [4] * 200, n=2)  # the partner stays: neither expert predicts it, weights stay equal
    assert np.allclose(moe.beliefs(), 0.5)
    share = (acts == 1).mean()
    assert 0.35 < share < 0.65 and set(np.unique(acts)) == {1, 2}


def test_complement_response_acts_with_the_mapped_policy():
    experts = [FixedPolicy(a_robot=1, a_human=0), FixedPolicy(a_robot=2, a_human=5)]
    moe = MoEAgent(experts, gamma=0.9, response=[1, 0])
    acts = play(moe, [5] * 10)
    assert np.allclose(moe.beliefs()[:, 1], 1.0)  # it still recognises strategy 1 ...
    assert (acts[1:] == 1).all()  # ... but answers with policy 0's action
    with pytest.raises(ValueError):
        MoEAgent(experts, response=[0, 2])


def test_likelihood_belief_with_separate_human_models():
    # the experts' own human predictions are useless (both predict 'stay'); the human models differ
    experts = [FixedPolicy(a_robot=1, a_human=4), FixedPolicy(a_robot=2, a_human=4)]
    humans = [FixedPolicy(a_robot=0, a_human=0, p=0.6), FixedPolicy(a_robot=0, a_human=5, p=0.6)]
    paper = MoEAgent(experts, gamma=0.9)
    play(paper, [5] * 10)
    assert np.allclose(paper.beliefs(), 0.5)  # the experts cannot tell the partners apart
    moe = MoEAgent(experts, gamma=0.9, human_models=humans, belief="likelihood")
    acts = play(moe, [5] * 10)
    # log-likelihood ratio per step: log(0.6 / 0.08); after t steps w_1 = 1 / (1 + ratio^-sum(gamma^j))
    ratio = np.log(0.6 / 0.08)
    d = sum(0.9 ** j for j in range(10)) * ratio
    assert np.allclose(moe.beliefs()[:, 1], 1 / (1 + np.exp(-d)))
    assert (acts[1:] == 2).all()
    bc_mismatch = MoEAgent(experts, gamma=0.9, human_models=humans)  # Algorithm 2's rule, other human models
    play(bc_mismatch, [5] * 10)
    assert np.allclose(bc_mismatch.beliefs()[:, 1], 1.0)
    with pytest.raises(ValueError):
        MoEAgent(experts, human_models=humans[:1])
    with pytest.raises(ValueError):
        MoEAgent(experts, belief="vibes")


def test_registered_variants_use_the_bc_models_of_the_library():
    from mesh.agents.library import load

    moe = load("mesh-bayes", "cramped_room")
    assert moe.belief == "likelihood" and [h.name for h in moe.human_models] == ["bc:0", "bc:1"]
    assert load("mesh-bc", "cramped_room").belief == "mismatch" and load("mesh", "cramped_room").human_models is None
