"""One member per game: PopulationAgent over a PolicyPool (separate policies) and over a stacked Population."""

from __future__ import annotations

import numpy as np

from mesh.agents.members import PolicyPool, PopulationAgent
from mesh.env.agent import StayAgent, sample_actions
from mesh.env.engine import Engine
from mesh.env.features import featurize
from mesh.policies.bc import BCPolicy
from mesh.policies.population import Population
from mesh.rollouts.play import play


class Fixed:
    """A policy with one action distribution whatever it sees."""

    def __init__(self, probs):
        self.p = np.asarray(probs, np.float64) / np.sum(probs)

    def probs(self, obs):
        return np.repeat(self.p[None], obs.shape[0], axis=0)


def _random_bc(rng, hidden=8) -> BCPolicy:
    weights = [rng.normal(size=(hidden, 96)).astype(np.float32), rng.normal(size=(6, hidden)).astype(np.float32)]
    biases = [rng.normal(size=hidden).astype(np.float32), rng.normal(size=6).astype(np.float32)]
    return BCPolicy(weights, biases, np.zeros(96, np.float32), np.ones(96, np.float32), {})


def _observations(n: int):
    eng = Engine("cramped_room")
    state = eng.reset(n)
    for _ in range(5):
        eng.step(state, np.random.default_rng(0).integers(0, 6, size=(n, 2)))
    return eng.layout, state, featurize(eng.layout, state)


def test_a_pool_and_a_stacked_population_of_the_same_members_give_the_same_probabilities():
    rng = np.random.default_rng(0)
    policies = [_random_bc(rng) for _ in range(3)]
    stacked = Population.stack("cramped_room", [("t1", 0), ("t1", 1), ("t2", 0)], policies)
    pool = PolicyPool(policies, stacked.names, [0, 1, 0])
    lay, state, obs = _observations(7)
    both = [PopulationAgent(members, seed=0, games_per_member=2) for members in (stacked, pool)]
    for agent in both:
        agent.reset(lay, 1, n=7)
    assert both[0].game_members.tolist() == both[1].game_members.tolist() == [0, 0, 1, 1, 2, 2, 0]
    assert both[1].game_member_names[2] == "t1:1" and both[1].game_labels.tolist() == [0, 0, 1, 1, 0, 0, 0]
    np.testing.assert_allclose(both[0].action_probs(state, obs), both[1].action_probs(state, obs), atol=1e-6, rtol=0)


def test_a_pool_without_unsticking_samples_its_members_probabilities_as_they_are():
    stay, move = [0.01, 0, 0, 0, 0.99, 0], [0, 0.5, 0.5, 0, 0, 0]  # member 0 almost always stays
    pool = PolicyPool([Fixed(stay), Fixed(move)], ["gt:a", "gt:b"])
    roll = play(PopulationAgent(pool, seed=3, unstick=False), StayAgent(), "cramped_room", games=4, seed=None,
                agent_index=0, horizon=12)
    probs = np.array([Fixed(stay).p] * 2 + [Fixed(move).p] * 2)
    rng = np.random.default_rng(3)
    expected = np.stack([sample_actions(probs, rng) for _ in range(12)])
    np.testing.assert_array_equal(roll.actions[:, :, 0], expected)
    # with the unsticking rule (the BC population's) a chef that stayed three steps may not stay again
    unstuck = play(PopulationAgent(pool, seed=3), StayAgent(), "cramped_room", games=4, seed=None, agent_index=0,
                   horizon=12)
    assert not np.array_equal(unstuck.actions[:, :, 0], expected)
