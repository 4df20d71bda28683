"""The fast PPO loop: its advantages equal SB3's, its network exports exactly, its run is seeded."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mesh.agents import make_agent
from mesh.errors import MeshError
from mesh.learn.fast_ppo import build_actor_critic, gae
from mesh.learn.ppo import PPOConfig, export_policy, train_ppo
from mesh.learn.shaping import RewardConfig
from mesh.policies.ppo import PPOPolicy

LAYOUT = "cramped_room"


def test_gae_equals_sb3_rollout_buffer():
    from gymnasium import spaces
    from stable_baselines3.common.buffers import RolloutBuffer

    rng = np.random.default_rng(0)
    steps, n = 12, 5
    rewards = rng.normal(size=(steps, n)).astype(np.float32)
    values = rng.normal(size=(steps, n)).astype(np.float32)
    dones = (rng.random((steps, n)) < 0.2).astype(np.float32)
    last_values = rng.normal(size=n).astype(np.float32)
    buf = RolloutBuffer(steps, spaces.Box(-1, 1, (3,)), spaces.Discrete(6), n_envs=n, gamma=0.97, gae_lambda=0.9)
    starts = np.ones(n, np.float32)  # SB3 stores "episode start" of each step: the previous step's done
    for t in range(steps):
        buf.add(np.zeros((n, 3), np.float32), np.zeros((n, 1)), rewards[t], starts, torch.as_tensor(values[t]),
                torch.zeros(n))
        starts = dones[t]
    buf.compute_returns_and_advantage(torch.as_tensor(last_values), dones[-1])
    adv, ret = gae(rewards, values, dones, last_values, 0.97, 0.9)
    np.testing.assert_allclose(adv, buf.advantages, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, buf.returns, rtol=1e-5, atol=1e-5)


def test_exported_fast_actor_gives_the_networks_probabilities():
    from mesh.env.engine import Engine
    from mesh.env.features import featurize
    from mesh.env.layout import load_layout
    from mesh.learn.vecenv import observation_scale

    torch.manual_seed(0)
    net = build_actor_critic(96, 6, (64, 64), "relu")
    with torch.no_grad():
        for p in net.action_head.parameters():
            p.normal_()  # an untrained head gives near-uniform probabilities
    eng = Engine(load_layout(LAYOUT))
    state = eng.reset(64)
    rng = np.random.default_rng(5)
    for _ in range(40):
        eng.step(state, rng.integers(0, 6, (64, 2)))
    raw = featurize(eng.layout, state)[:, 0]
    scaled = torch.as_tensor(raw * observation_scale(eng.layout), dtype=torch.float32)
    with torch.no_grad():
        probs = torch.softmax(net(scaled)[0], dim=1).numpy()
    exported = PPOPolicy.from_payload(export_policy(net, PPOConfig(), LAYOUT))
    np.testing.assert_allclose(exported.probs(raw), probs, atol=1e-5)
    assert np.abs(probs - probs.mean(axis=0)).max() > 1e-3


def test_fast_runs_repeat_exactly_with_a_seed(tmp_path):
    cfg = dict(total_steps=3200, n_envs=16, n_steps=100, n_epochs=2, batch_size=400, horizon=100, loop="fast",
               reward=RewardConfig(shaping_horizon=1e9))
    runs = [train_ppo(LAYOUT, make_agent("random", None, seed=1), PPOConfig(seed=s, **cfg), tmp_path / f"{i}",
                      tensorboard=False) for i, s in enumerate((0, 0, 1))]
    w = [[np.asarray(t) for t in r.payload["weights"]] for r in runs]
    assert all(np.array_equal(a, b) for a, b in zip(w[0], w[1], strict=True))
    assert not all(np.array_equal(a, b) for a, b in zip(w[0], w[2], strict=True))


class _FailingPartner:
    """A partner whose second move raises (as a broken partner model would, inside the worker)."""

    def __init__(self):
        self.moves = 0
        self.rng = np.random.default_rng(0)

    def reset(self, layout, index, n=None):
        self.n = len(np.atleast_1d(index))

    def act(self, state, obs):
        self.moves += 1
        if self.moves > 1:
            raise ValueError("partner model broke")
        return np.zeros(state.n, np.int64)

    def observe(self, joint, result):
        pass


def test_a_failing_rollout_worker_ends_the_overlap_run_with_its_error(tmp_path):
    cfg = PPOConfig(total_steps=3200, n_envs=16, n_steps=100, n_epochs=1, batch_size=400, horizon=100, loop="overlap",
                    reward=RewardConfig(shaping_horizon=1e9))
    with pytest.raises(MeshError, match="partner model broke"):
        train_ppo(LAYOUT, _FailingPartner(), cfg, tmp_path, tensorboard=False)
