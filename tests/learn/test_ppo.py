"""PPO with a fixed partner: the training games, rewards, a tiny run that learns, resume, the agent."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mesh.agents import make_agent
from mesh.env.agent import Agent
from mesh.env.events import EV_POT_ONION
from mesh.env.layout import load_layout
from mesh.errors import MeshError
from mesh.learn.games import TrainingGames
from mesh.learn.ppo import PPOConfig, read_curve, train_ppo
from mesh.learn.shaping import RewardConfig, TrainingReward, event_features, scale_theta
from mesh.policies.ppo import PPOPolicy

LAYOUT = "cramped_room"


class CountingStay(Agent):
    """Stays; records the batch sizes and indices it was asked for."""

    def __init__(self):
        super().__init__(0)
        self.calls: list[int] = []
        self.resets: list[np.ndarray] = []

    def reset(self, layout, index, n=None):
        super().reset(layout, index, n)
        self.resets.append(self.index.copy())

    def act(self, state, obs):
        self.calls.append(state.n)
        return np.full(state.n, 4, np.int64)


def _env(partner, n=16, horizon=400, **reward):
    return TrainingGames(LAYOUT, partner, TrainingReward(RewardConfig(**reward)), n_envs=n, horizon=horizon,
                            seed=3)


def test_games_restart_together_redraw_the_learner_and_batch_the_partner():
    partner = CountingStay()
    env = _env(partner, n=32)
    obs = env.reset()
    assert obs.shape == (32, 96) and obs.dtype == np.float32
    assert np.abs(obs).max() <= 1.0
    seen = []
    captured = []
    step = env.engine.step

    def spy(state, joint, **kw):
        captured.append(joint.copy())
        return step(state, joint, **kw)

    env.engine.step = spy
    for _episode in range(3):
        learner = env.learner.copy()
        seen.append(learner)
        np.testing.assert_array_equal(partner.index, 1 - learner)
        for t in range(400):
            acts = np.full(32, 5 if t % 2 else 0)
            obs, rew, done = env.step(acts)
            j = captured[-1]
            rows = np.arange(32)
            assert (j[rows, learner] == acts).all() and (j[rows, 1 - learner] == 4).all()
            if t < 399:
                assert not done.any()
            else:
                assert done.all()
        assert (env.state.t == 0).all()
    assert all(n == 32 for n in partner.calls) and len(partner.calls) == 1200  # one batched call per step
    both = np.concatenate(seen)
    assert 0 < both.mean() < 1  # the learner plays both chefs
    assert not all(np.array_equal(seen[0], s) for s in seen[1:])  # redrawn each episode
    assert len(env.episode_log) == 3


def test_reward_schedule_and_strategy_scaling():
    r = TrainingReward(RewardConfig(shaping_horizon=1000))
    assert r.factor(0) == 1.0 and r.factor(500) == 0.5 and r.factor(2000) == 0.0
    w = scale_theta([0.5, -2.0, 0.1, 1.0, 0.0, 1.5])
    assert np.abs(w).max() == pytest.approx(20.0) and w[1] == pytest.approx(-20.0)
    with pytest.raises(MeshError):
        scale_theta([0.0] * 6)
    with pytest.raises(MeshError):
        RewardConfig(kind="strategy", theta=[1.0, 2.0]).validate()
    with pytest.raises(MeshError):
        RewardConfig(kind="nope").validate()


def test_strategy_reward_pays_theta_for_the_learners_events():
    # theta puts weight only on "onion into an empty pot": scaled, one such event pays one soup (20)
    env = _env(make_agent("stay", None), n=4, kind="strategy", theta=[1, 0, 0, 0, 0, 0], shaping_horizon=0)
    env.reset()
    # cramped_room: chef 1 at (1, 2) walks up, takes an onion at (0, 1) and puts it into the pot at
    # (2, 0) on step 6; chef 2 at (3, 1) takes one from (4, 1) and reaches the pot on step 5. A second
    # onion goes into the (now partly filled) pot, which theta does not pay for.
    plans = {0: [0, 3, 5, 2, 0, 5, 3, 5, 2, 0, 5], 1: [2, 5, 3, 0, 5, 2, 5, 3, 0, 5, 4]}
    empty_pot_step = {0: 5, 1: 4}
    learner = env.learner.copy()
    assert set(learner) == {0, 1}, learner  # seed 3 draws both seats among the 4 games
    rewards = []
    for t in range(11):
        acts = np.array([plans[int(i)][t] for i in learner])
        _, rew, _ = env.step(acts)
        rewards.append(rew)
    rewards = np.array(rewards)  # (steps, games)
    for g, i in enumerate(learner):
        expected = np.zeros(11)
        expected[empty_pot_step[int(i)]] = 20.0
        np.testing.assert_array_equal(rewards[:, g], expected)


def test_event_features_shape():
    from mesh.env.events import Events

    ev = Events.empty(3)
    ev.code[1, 0] = EV_POT_ONION
    f = event_features(ev)
    assert f.shape == (3, 2, 6) and f[1, 0, 1] == 1.0 and f.sum() == 1.0


def _tiny_config(**kw) -> PPOConfig:
    base = dict(total_steps=24_000, n_envs=16, n_steps=100, n_epochs=4, batch_size=400, learning_rate=3e-3,
                lr_final=1e-3, clip_range=0.2, ent_coef=0.01, ent_coef_final=0.01, horizon=100,
                checkpoint_every=1600, seed=0, reward=RewardConfig(shaping_horizon=1e9))
    base.update(kw)
    return PPOConfig(**base)


def _onions_in_pot(payload, games=32) -> float:
    from mesh.agents.ppo_agent import PPOAgent
    from mesh.rollouts.play import play

    roll = play(PPOAgent(PPOPolicy.from_payload(payload), seed=1), make_agent("stay", None), LAYOUT, games, seed=0,
                agent_index=0, horizon=100)
    return float((roll.codes[:, :, 0] == EV_POT_ONION).sum() / games)


def test_tiny_ppo_improves_over_untrained(tmp_path):
    cfg = _tiny_config()
    untrained = train_ppo(LAYOUT, make_agent("stay", None), _tiny_config(total_steps=1), tmp_path / "u")
    res = train_ppo(LAYOUT, make_agent("stay", None), cfg, tmp_path / "t")
    curve = read_curve(tmp_path / "t" / "curve.csv")
    assert len(curve) >= 10 and curve[-1]["env_steps"] == cfg.total_steps
    assert np.mean([r["return_mean"] for r in curve[-3:]]) > np.mean([r["return_mean"] for r in curve[:3]]) + 1.0
    assert _onions_in_pot(res.payload) > _onions_in_pot(untrained.payload) + 0.5


def test_killed_run_resumes_from_checkpoint(tmp_path):
    cfg = _tiny_config(total_steps=8000)

    def interrupt(row):
        if row["env_steps"] >= 4800:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_ppo(LAYOUT, make_agent("stay", None), cfg, tmp_path, progress=interrupt)
    assert (tmp_path / "checkpoint.pt").exists()
    res = train_ppo(LAYOUT, make_agent("stay", None), cfg, tmp_path)
    assert res.metrics["resumed_from"] == 3200 and res.metrics["env_steps"] == 8000  # last checkpoint
    steps = [r["env_steps"] for r in read_curve(tmp_path / "curve.csv")]
    assert steps == sorted(set(steps)) and steps[-1] == 8000  # no duplicated rows after the resume
    other = _tiny_config(total_steps=8000, seed=1)  # a different config starts afresh
    assert train_ppo(LAYOUT, make_agent("stay", None), other, tmp_path).metrics["resumed_from"] == 0


def test_a_kill_between_the_checkpoint_and_its_json_resumes_from_the_checkpoint(tmp_path):
    """checkpoint.json one checkpoint behind its model file (a kill between the two writes): the
    run goes on from the model file's steps, as an uninterrupted resume from there would."""
    import json

    cfg = _tiny_config(total_steps=8000)

    def interrupt(row):
        if row["env_steps"] >= 4800:
            raise KeyboardInterrupt

    for folder in (tmp_path / "lagging", tmp_path / "consistent"):
        with pytest.raises(KeyboardInterrupt):
            train_ppo(LAYOUT, make_agent("stay", None), cfg, folder, progress=interrupt)
    meta_path = tmp_path / "lagging" / "checkpoint.json"
    meta = json.loads(meta_path.read_text())
    assert meta["env_steps"] == 3200
    meta_path.write_text(json.dumps({**meta, "env_steps": 1600}))  # as if killed before the .json's write
    lagging = train_ppo(LAYOUT, make_agent("stay", None), cfg, tmp_path / "lagging")
    consistent = train_ppo(LAYOUT, make_agent("stay", None), cfg, tmp_path / "consistent")
    assert lagging.metrics["resumed_from"] == consistent.metrics["resumed_from"] == 3200
    for a, b in zip(lagging.payload["weights"], consistent.payload["weights"], strict=True):
        assert torch.equal(a, b)


def test_config_validation():
    with pytest.raises(MeshError):
        _tiny_config(n_envs=0).validate()
    with pytest.raises(MeshError):
        _tiny_config(batch_size=10**7).validate()
    with pytest.raises(MeshError):
        _tiny_config(activation="gelu").validate()
    cfg = _tiny_config()
    assert PPOConfig.from_dict(cfg.to_dict()).to_dict() == cfg.to_dict()
    assert "loop" not in cfg.to_dict()
    assert PPOConfig.from_dict({**cfg.to_dict(), "loop": "overlap"}) == cfg  # a config saved by an older version


def test_library_agents_baseline_and_strategy(tmp_path, monkeypatch):
    import mesh.agents.ppo_agent  # noqa: F401  (registers the names)
    from mesh.policies import artifacts

    monkeypatch.setenv("MESH_PRETRAINED", str(tmp_path))
    res = train_ppo(LAYOUT, make_agent("stay", None), _tiny_config(total_steps=1), tmp_path / "w")
    folder = artifacts.artifact_dir("train", LAYOUT)
    artifacts.save_model(folder / "baseline.pt", res.payload)
    artifacts.save_model(folder / "strategy_1.pt", res.payload)
    lay = load_layout(LAYOUT)
    a = make_agent("baseline", lay, seed=0, protocol="train")
    s = make_agent("strategy:1", lay, seed=0, protocol="train")
    obs = np.random.default_rng(0).normal(size=(5, 2, 96)).astype(np.float32)
    a.reset(lay, np.zeros(5, np.int64))
    s.reset(lay, np.zeros(5, np.int64))
    np.testing.assert_allclose(a.action_probs(None, obs), s.action_probs(None, obs))
    np.testing.assert_allclose(a.action_probs(None, obs).sum(axis=1), 1.0)
    assert a.act(None, obs).shape == (5,)
    with pytest.raises(MeshError, match="mesh train"):
        make_agent("strategy:7", lay, protocol="train")


@pytest.mark.parametrize("activation, arch", [("relu", (64, 64)), ("tanh", (32,))])
def test_exported_policy_gives_the_actors_probabilities(activation, arch):
    from mesh.learn.games import observation_scale
    from mesh.learn.ppo import ActorCritic, export_policy

    torch.manual_seed(0)
    net = ActorCritic(96, 6, arch, activation)
    with torch.no_grad():
        for p in net.action_head.parameters():
            p.normal_()  # an untrained head gives near-uniform probabilities
    raw = _states_obs()  # featurize's own scale, as the library agents see it
    exported = PPOPolicy.from_payload(export_policy(net, _tiny_config(activation=activation, net_arch=arch), LAYOUT))
    with torch.no_grad():
        scaled = torch.as_tensor(raw * observation_scale(load_layout(LAYOUT)), dtype=torch.float32)
        probs = torch.softmax(net(scaled)[0], dim=1).numpy()
    np.testing.assert_allclose(exported.probs(raw), probs, atol=1e-5)
    assert exported.activation == activation and len(exported.weights) == len(arch) + 1
    assert np.abs(probs - probs.mean(axis=0)).max() > 1e-3  # the probabilities depend on the state


def _states_obs(n=64):
    from mesh.env.engine import Engine
    from mesh.env.features import featurize

    eng = Engine(load_layout(LAYOUT))
    state = eng.reset(n)
    rng = np.random.default_rng(5)
    for _ in range(40):
        eng.step(state, rng.integers(0, 6, (n, 2)))
    return featurize(eng.layout, state)[:, 0]


def test_bc_initialised_actor_starts_as_the_bc_policy_and_warmup_freezes_it(tmp_path):
    from mesh.agents.library import load

    partner = load("bc_all", LAYOUT, protocol="train", seed=1)
    obs = _states_obs()
    frozen = train_ppo(LAYOUT, partner, _tiny_config(total_steps=3200, init_actor="bc", actor_warmup_steps=10**9), tmp_path / "f")
    p_bc = partner.policy.probs(obs)
    p_frozen = PPOPolicy.from_payload(frozen.payload).probs(obs)
    assert np.abs(p_frozen - p_bc).max() < 1e-5  # same network, other input scaling
    learnt = train_ppo(LAYOUT, partner, _tiny_config(total_steps=3200, init_actor="bc"), tmp_path / "l")
    p_learnt = PPOPolicy.from_payload(learnt.payload).probs(obs)
    assert np.abs(p_learnt - p_bc).max() > 1e-3  # without the warm-up the actor moves at once
    with pytest.raises(MeshError, match="do not match"):
        train_ppo(LAYOUT, partner, _tiny_config(total_steps=3200, init_actor="bc", net_arch=(32,)),
                  tmp_path / "x")
    with pytest.raises(MeshError):
        _tiny_config(init_actor="sp").validate()
