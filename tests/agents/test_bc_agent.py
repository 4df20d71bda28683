"""BCAgent: own-row observations, sampling vs argmax, the unsticking rule."""

from __future__ import annotations

import numpy as np

from mesh.agents.bc_agent import BCAgent
from mesh.env.agent import StayAgent
from mesh.env.layout import load_layout
from mesh.rollouts.play import play


class FixedPolicy:
    """Always the same distribution; records the observations it saw."""

    def __init__(self, probs):
        self.p = np.asarray(probs, float)
        self.seen = []

    def probs(self, obs):
        self.seen.append(obs.copy())
        return np.tile(self.p, (obs.shape[0], 1))


def test_uses_own_rows_of_the_observation():
    pol = FixedPolicy([0, 0, 0, 0, 1, 0])
    agent = BCAgent(pol, seed=0, unstick=False)
    agent.reset(load_layout("cramped_room"), np.array([0, 1]))
    obs = np.arange(2 * 2 * 96, dtype=np.float32).reshape(2, 2, 96)
    from mesh.env.engine import Engine

    state = Engine("cramped_room").reset(2)
    agent.act(state, obs)
    np.testing.assert_array_equal(pol.seen[0], np.stack([obs[0, 0], obs[1, 1]]))


def test_unstick_removes_the_repeated_action():
    pol = FixedPolicy([0.001, 0, 0, 0, 0.999, 0])  # almost always STAY
    roll = play(BCAgent(pol, greedy=True), StayAgent(), "cramped_room", games=3, seed=0, agent_index=0, horizon=8)
    acts = roll.actions[:, :, 0]
    assert (acts[:3] == 4).all()  # three STAYs leave the pose unchanged ...
    assert (acts[3] == 0).all()  # ... so the fourth action cannot be STAY


def test_without_unstick_it_stays():
    pol = FixedPolicy([0.001, 0, 0, 0, 0.999, 0])
    roll = play(BCAgent(pol, greedy=True, unstick=False), StayAgent(), "cramped_room", 2, 0, 1, horizon=8)
    assert (roll.actions[:, :, 1] == 4).all()


def test_sampling_is_seeded():
    pol = FixedPolicy(np.full(6, 1 / 6))
    a = play(BCAgent(pol), StayAgent(), "cramped_room", 4, seed=5, horizon=20).actions
    b = play(BCAgent(pol), StayAgent(), "cramped_room", 4, seed=5, horizon=20).actions
    np.testing.assert_array_equal(a, b)
