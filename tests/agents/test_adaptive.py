"""MESH-adapt: generalist-first commitment, per-position responses, the baseline as its all-zero case."""

from __future__ import annotations

import numpy as np
import pytest

from mesh.agents.adaptive import AdaptiveAgent
from mesh.env import Engine, featurize
from mesh.env.agent import Agent


class OneAction(Agent):
    """Probability ``p`` on action ``a`` for whichever chef it plays."""

    def __init__(self, a: int, p: float = 0.9):
        super().__init__()
        self.a, self.p = a, p

    def action_probs(self, state, obs):
        probs = np.full((state.n, 6), (1 - self.p) / 5)
        probs[:, self.a] = self.p
        return probs


def run(agent, partner_actions, n=2, index=0):
    eng = Engine("cramped_room")
    s = eng.reset(n)
    agent.reset(eng.layout, np.asarray(index) if np.ndim(index) else index, n=n)
    acts, chosen = [], []
    for a_h in partner_actions:
        obs = featurize(eng.layout, s)
        a_r = agent.act(s, obs)
        chosen.append(agent.chosen.copy())
        joint = np.zeros((n, 2), np.int64)
        joint[np.arange(n), agent.index] = a_r
        joint[np.arange(n), 1 - agent.index] = a_h
        agent.observe(joint, eng.step(s, joint))
        acts.append(a_r)
    return np.array(acts), np.array(chosen)


def agent_with(response, threshold=0.9, rule="commit"):
    # policies: generalist plays 0, policy 1 plays 1, policy 2 plays 2; human model k predicts 3 + k
    pols = [OneAction(0, 1.0), OneAction(1, 1.0), OneAction(2, 1.0)]
    humans = [OneAction(3), OneAction(4)]
    return AdaptiveAgent(pols, humans, response, gamma=0.99, threshold=threshold, rule=rule,
                         action_rule="argmax")


def test_generalist_until_the_belief_is_sure_then_the_response():
    agent = agent_with([1, 2], threshold=0.99)
    acts, chosen = run(agent, [4] * 6)
    # posterior after j partner actions 'matching human model 1': 0.9^j / (0.9^j + 0.02^j)
    w = agent.belief_trace()[:, 0, 1]
    assert np.all(np.diff(w) > 0) and w[0] == pytest.approx(0.5)
    first_sure = int(np.argmax(w >= 0.99))
    assert (acts[:first_sure] == 0).all()  # generalist's action before the belief reaches the threshold
    assert (acts[first_sure:] == 2).all() and (chosen[first_sure:] == 2).all()  # response[1] = policy 2


def test_belief_is_the_discounted_posterior():
    agent = agent_with([1, 2])
    run(agent, [3, 3, 4], n=1)
    g = 0.99
    like = np.array([[0.9, 0.02], [0.9, 0.02], [0.02, 0.9]])
    d = sum(g ** (2 - j) * np.log(like[j]) for j in range(3))
    assert np.allclose(agent.beliefs()[0], np.exp(d) / np.exp(d).sum())


def test_response_depends_on_the_position_played():
    agent = agent_with([[1, 1], [2, 2]], threshold=0.0)  # chef 0: policy 1, chef 1: policy 2
    acts, _ = run(agent, [3] * 3, n=2, index=np.array([0, 1]))
    assert (acts[:, 0] == 1).all() and (acts[:, 1] == 2).all()


def test_mix_weights_are_the_belief_mapped_through_the_response():
    agent = agent_with([1, 1], rule="mix")
    run(agent, [3, 4, 3], n=2)
    w = agent.policy_weights()
    assert np.allclose(w.sum(axis=1), 1.0) and np.allclose(w[:, 1], 1.0)  # both strategies -> policy 1


def test_bad_configurations_are_refused():
    with pytest.raises(ValueError, match="response"):
        agent_with([1, 3])
    with pytest.raises(ValueError, match="rule"):
        agent_with([1, 1], rule="vote")
    with pytest.raises(ValueError, match="generalist"):
        AdaptiveAgent([OneAction(0)], [OneAction(3)] * 2, [0, 0])


def test_all_zero_response_plays_exactly_as_the_baseline():
    from mesh.agents.library import load
    from mesh.rollouts.play import play

    base = play(load("baseline", "cramped_room"), load("h_proxy", "cramped_room"), "cramped_room", 4, seed=3,
                agent_index=1, horizon=60)
    adapt = play(load("mesh-adapt", "cramped_room", response=[[0, 0], [0, 0]], generalist="baseline"),
                 load("h_proxy", "cramped_room"),
                 "cramped_room", 4, seed=3, agent_index=1, horizon=60)
    assert np.array_equal(base.actions, adapt.actions)


def test_shipped_cramped_room_choice_plays_as_popgen_and_forced_coordination_switches_by_seat():
    """The validated choices: cramped room plays popgen in both seats; forced coordination plays popgen
    as chef 1 and strategy 0's policy as chef 2 (docs/moe.md)."""
    from mesh.agents.adaptive import load_choice
    from mesh.agents.library import load
    from mesh.rollouts.play import play

    assert load_choice("cramped_room")["generalist"] == "popgen"
    ref = play(load("popgen", "cramped_room", train_seed=2), load("h_proxy", "cramped_room"), "cramped_room", 4,
               seed=5, agent_index=0, horizon=60)
    got = play(load("mesh-adapt", "cramped_room", train_seed=2), load("h_proxy", "cramped_room"), "cramped_room", 4,
               seed=5, agent_index=0, horizon=60)
    assert np.array_equal(ref.actions, got.actions)
    fc = load("mesh-adapt", "forced_coordination")
    assert fc.response.tolist() == [[0, 0, 0, 0], [1, 1, 1, 1]]


def test_registered_agent_reads_the_validated_choice_and_plays_in_the_study():
    from mesh.agents.adaptive import load_choice
    from mesh.agents.library import load
    from mesh.study.config import load_config
    from mesh.study.game import Game

    choice = load_choice("forced_coordination")
    agent = load("mesh-adapt", "forced_coordination", train_seed=1)
    assert agent.response.tolist() == np.broadcast_to(np.asarray(choice["response"]), (2, agent.k)).tolist()
    assert agent.policies[0].name == choice.get("generalist", "baseline")
    assert load_config(agents=["mesh-adapt", "baseline"]).agents == ("mesh-adapt", "baseline")
    sent: list[str] = []
    game = Game(round_id=1, participant_id=1, stage_index=0, stage={"kind": "round"}, layout="forced_coordination",
                agent="mesh-adapt", agent_index=1, n_steps=5, step_s=0.15, rules="2019", seed=0, send=sent.append)
    for _ in range(5):
        game.tick(0.0)
    assert game.finished and len(sent) == 5 and len(game.rows) == 5
    assert all(len(__import__("json").loads(r["beliefs"])) == agent.k for r in game.rows)
