"""The one PPO loop: its update is stable-baselines3's, a policy trains in a batch as it does alone,
its schedules and warm-up act per policy, and an interrupted batch resumes.

Tolerance: the batched matmuls of the rollout and the fused Adam round differently from plain
Linear layers and SB3's Adam, so weights agree to about 1e-7 after a few updates; the tests allow
1e-5 (a real coupling between policies, a wrong term in the loss or a schedule off by one update
moves them by 1e-3 or more).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from mesh.agents import make_agent
from mesh.agents.bc_agent import BCAgent
from mesh.agents.library import load_bc_policy
from mesh.errors import MeshError
from mesh.learn import ppo
from mesh.learn.games import TrainingGames
from mesh.learn.ppo import CURVE_FIELDS, Learner, PolicyJob, PPOBatch, PPOConfig, train_many, train_ppo
from mesh.learn.shaping import RewardConfig, TrainingReward

LAYOUT = "cramped_room"
SMALL = dict(n_envs=8, n_steps=100, n_epochs=2, batch_size=400, horizon=100)
TOL = 1e-5


def _weights(res) -> list[np.ndarray]:
    return [np.asarray(t) for t in res.payload["weights"]]


def _max_diff(a, b) -> float:
    return max(float(np.abs(x - y).max()) for x, y in zip(_weights(a), _weights(b), strict=True))


def _learner(config: PPOConfig) -> Learner:
    games = TrainingGames(LAYOUT, make_agent("stay", None), TrainingReward(config.reward), n_envs=config.n_envs,
                          horizon=config.horizon, seed=config.seed)
    return Learner(games, config)


def test_one_update_equals_sb3s_update_on_the_same_batch(monkeypatch):
    """Same initial weights, rollout, minibatch order and hyperparameters: after n_epochs of
    minibatches (GAE, normalised advantages, clipped surrogate, entropy, value loss, gradient
    clipping, Adam) the networks equal those of SB3's ``PPO.train``."""
    from stable_baselines3 import PPO as SB3PPO
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import DummyVecEnv

    from mesh.env.gym_env import OvercookedSingleAgentEnv

    cfg = PPOConfig(n_envs=4, n_steps=60, n_epochs=3, batch_size=48, learning_rate=1e-3, lr_final=1e-3,
                    gamma=0.97, gae_lambda=0.9, clip_range=0.1, ent_coef=0.02, ent_coef_final=0.02, vf_coef=0.7,
                    max_grad_norm=0.3, horizon=60, total_steps=10**6, seed=4)
    learner = _learner(cfg)
    batch = PPOBatch([learner])
    t_len, n, f = cfg.n_steps, cfg.n_envs, 96
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(t_len, n, f)).astype(np.float32)
    with torch.no_grad():
        logits, _ = learner.model(torch.from_numpy(obs.reshape(-1, f)))
    actions = rng.integers(0, 6, (t_len, n))
    true_logp = torch.log_softmax(logits, 1).gather(1, torch.from_numpy(actions.reshape(-1, 1))).numpy()
    logp = (true_logp.reshape(t_len, n) + rng.normal(0, 0.3, (t_len, n))).astype(np.float32)  # ratios off 1: clips
    rewards = rng.normal(size=(t_len, n)).astype(np.float32)
    values = rng.normal(size=(t_len, n)).astype(np.float32)
    dones = (rng.random((t_len, n)) < 0.1).astype(np.float32)
    last_values = rng.normal(size=n).astype(np.float32)
    batch.obs[0], batch.actions[0], batch.logp[0] = obs, actions, logp
    batch.rewards[0], batch.values[0], batch.dones[0] = rewards, values, dones
    learner.last_values = last_values

    venv = DummyVecEnv([lambda: OvercookedSingleAgentEnv(LAYOUT)] * n)
    model = SB3PPO("MlpPolicy", venv, n_steps=t_len, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs,
                   learning_rate=cfg.learning_rate, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
                   clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef,
                   max_grad_norm=cfg.max_grad_norm, device="cpu", seed=0,
                   policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.ReLU})
    model.set_logger(Logger(folder=None, output_formats=[]))
    pol = model.policy
    ours = learner.model
    pairs = list(zip([m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
                     + [m for m in pol.mlp_extractor.value_net if isinstance(m, torch.nn.Linear)]
                     + [pol.action_net, pol.value_net], ours.actor_linears()[:-1] + ours.critic_linears()[:-1]
                     + [ours.action_head, ours.value_head], strict=True))
    with torch.no_grad():
        for theirs, mine in pairs:
            theirs.weight.copy_(mine.weight)
            theirs.bias.copy_(mine.bias)
    buf = model.rollout_buffer
    buf.reset()
    starts = np.ones(n, np.float32)  # SB3 stores each step's "episode start": the previous step's done
    for t in range(t_len):
        buf.add(obs[t], actions[t][:, None], rewards[t], starts, torch.from_numpy(values[t]), torch.from_numpy(logp[t]))
        starts = dones[t]
    buf.compute_returns_and_advantage(torch.from_numpy(last_values), dones[-1])

    # SB3 draws each epoch's minibatch order with np.random.permutation over its env-major buffer; it
    # gets the orders this loop draws from its generator, mapped from time-major sample t*n+e to e*T+t
    gen = torch.Generator()
    gen.set_state(learner.gen.get_state())
    orders = [(lambda p: (p % n) * t_len + p // n)(torch.randperm(t_len * n, generator=gen).numpy())
              for _ in range(cfg.n_epochs)]
    learner.set_schedules()
    batch.update()
    monkeypatch.setattr(np.random, "permutation", lambda size: orders.pop(0))
    model.train()
    assert orders == []
    for theirs, mine in pairs:
        np.testing.assert_allclose(mine.weight.detach().numpy(), theirs.weight.detach().numpy(), atol=TOL)
        np.testing.assert_allclose(mine.bias.detach().numpy(), theirs.bias.detach().numpy(), atol=TOL)
    moved = max(float((mine.weight.detach() - w0).abs().max()) for (_, mine), w0 in
                zip(pairs, [torch.from_numpy(np.asarray(x)) for x in _initial_weights(cfg)], strict=True))
    assert moved > 100 * TOL  # the update did change the networks


def _initial_weights(cfg: PPOConfig) -> list[np.ndarray]:
    """The weights of a fresh learner of ``cfg``, in the order of the SB3 test's pairs."""
    m = _learner(cfg).model
    lins = m.actor_linears()[:-1] + m.critic_linears()[:-1] + [m.action_head, m.value_head]
    return [lin.weight.detach().numpy().copy() for lin in lins]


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
    starts = np.ones(n, np.float32)
    for t in range(steps):
        buf.add(np.zeros((n, 3), np.float32), np.zeros((n, 1)), rewards[t], starts, torch.as_tensor(values[t]),
                torch.zeros(n))
        starts = dones[t]
    buf.compute_returns_and_advantage(torch.as_tensor(last_values), dones[-1])
    adv, ret = ppo.gae(rewards, values, dones, last_values, 0.97, 0.9)
    np.testing.assert_allclose(adv, buf.advantages, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, buf.returns, rtol=1e-5, atol=1e-5)


def test_schedules_anneal_per_policy_and_the_warmup_freezes_the_actor():
    cfg = PPOConfig(**SMALL, total_steps=8000, learning_rate=1e-3, lr_final=2e-4, ent_coef=0.04,
                    ent_coef_final=0.004, actor_warmup_steps=1600)
    ln = _learner(cfg)
    seen = []
    for steps in (0, 800, 1600, 7200):
        ln.num_timesteps = steps
        ln.set_schedules()
        seen.append((ln.ent_coef, ln.opt.param_groups[0]["lr"], ln.model.action_head.weight.requires_grad,
                     ln.model.value_head.weight.requires_grad))
    # entropy: from the steps before the rollout; learning rate: from the steps after it (SB3's progress)
    assert [s[0] for s in seen] == pytest.approx([0.04, 0.0364, 0.0328, 0.0076])
    assert [s[1] for s in seen] == pytest.approx([9.2e-4, 8.4e-4, 7.6e-4, 2e-4])
    assert [s[2] for s in seen] == [False, False, True, True] and all(s[3] for s in seen)
    ln.num_timesteps = 9600  # past the end: the entropy bonus stays at its final value
    ln.set_schedules()
    assert ln.ent_coef == pytest.approx(0.004)


def _bc_job(j: int, tmp_path, tag: str, **settings) -> PolicyJob:
    """A PPO_BC-style policy j (BC start, actor warm-up), small."""
    bc = load_bc_policy("bc_all", LAYOUT, "train")
    cfg = PPOConfig(**{**SMALL, "total_steps": 2400, "seed": 500 + j, "init_actor": "bc", "actor_warmup_steps": 800,
                       "reward": RewardConfig(shaping_horizon=1e9), **settings})
    return PolicyJob(LAYOUT, BCAgent(bc, seed=501 + j), cfg, tmp_path / f"{tag}{j}", bc)


def test_each_policy_of_a_batch_trains_as_it_would_alone(tmp_path):
    settings = [{}, {"learning_rate": 1e-3, "actor_warmup_steps": 0}, {"ent_coef": 0.05, "clip_range": 0.1},
                {"actor_warmup_steps": 10**9}]
    batch = train_many([_bc_job(j, tmp_path, "b", **s) for j, s in enumerate(settings)])
    for j, s in list(enumerate(settings))[1:3]:
        alone = train_ppo(**{k: v for k, v in vars(_bc_job(j, tmp_path, "a", **s)).items()})
        assert _max_diff(alone, batch[j]) < TOL
        assert [r["return_mean"] for r in alone.curve] == pytest.approx([r["return_mean"] for r in batch[j].curve])
    assert _max_diff(batch[0], batch[1]) > 1e-3  # different seeds and settings give different policies
    start = load_bc_policy("bc_all", LAYOUT, "train")
    assert np.abs(_weights(batch[0])[-1] - start.weights[-1]).max() > 20 * TOL  # the head moved away from BC's
    np.testing.assert_allclose(_weights(batch[3])[-1], start.weights[-1], atol=1e-6)  # warm-up: the actor is BC's
    np.testing.assert_allclose(_weights(batch[3])[1], start.weights[1], atol=1e-6)
    assert all(r.metrics["together"] == 4 and r.metrics["env_steps"] == 2400 for r in batch)
    for r in batch:  # one curve row per rollout, every field filled
        assert [row["env_steps"] for row in r.curve] == [800, 1600, 2400]
        assert set(r.curve[0]) == set(CURVE_FIELDS) - {"eval_p0", "eval_p1"}
    assert [row["ent_coef"] for row in batch[2].curve] == pytest.approx([0.05, 0.05 - 0.047 / 3, 0.05 - 0.094 / 3])


def test_a_batch_needs_equal_array_shapes(tmp_path):
    jobs = [PolicyJob(LAYOUT, make_agent("random", None, seed=1), PPOConfig(seed=s, **SMALL, total_steps=800),
                      tmp_path / f"{s}") for s in range(2)]
    jobs[1] = replace(jobs[1], config=replace(jobs[1].config, n_envs=4, batch_size=400))
    with pytest.raises(MeshError, match="n_envs"):
        train_many(jobs)


def test_an_interrupted_batch_resumes_from_its_checkpoints(tmp_path, monkeypatch):
    def jobs(folder):
        return [PolicyJob(LAYOUT, make_agent("random", None, seed=1 + s),
                          PPOConfig(seed=s, **SMALL, total_steps=2400, checkpoint_every=800), tmp_path / folder / f"r{s}")
                for s in range(2)]

    calls = {"n": 0}
    update = PPOBatch.update

    def failing_update(self):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        update(self)

    monkeypatch.setattr(PPOBatch, "update", failing_update)
    with pytest.raises(KeyboardInterrupt):
        train_many(jobs("killed"))
    monkeypatch.setattr(PPOBatch, "update", update)
    res = train_many(jobs("killed"))
    assert [r.metrics["resumed_from"] for r in res] == [800, 800]
    assert [[row["env_steps"] for row in r.curve] for r in res] == [[800, 1600, 2400]] * 2


def test_the_critic_thread_changes_where_the_update_runs_not_its_numbers(tmp_path):
    """The update's critic half in a helper thread (the default) gives the same weights, to the bit, as
    the whole update in this thread, for one policy and for a batch; and the setting is not keyed."""
    from mesh.learn.jobs import Job

    for k in (1, 2):
        threaded = train_many([_bc_job(j, tmp_path, f"t{k}-", actor_warmup_steps=0) for j in range(k)])
        alone = train_many([_bc_job(j, tmp_path, f"s{k}-", actor_warmup_steps=0, critic_thread=False)
                            for j in range(k)])
        for a, b in zip(threaded, alone, strict=True):
            assert all(np.array_equal(x, y) for x, y in zip(_weights(a), _weights(b), strict=True))
            assert [r["return_mean"] for r in a.curve] == [r["return_mean"] for r in b.curve]
    assert _max_diff(threaded[0], threaded[1]) > 1e-3  # the comparison sees different policies apart
    keys = [Job("ppo", LAYOUT, "train", "baseline", {"ppo": PPOConfig(critic_thread=flag).to_dict()}, "").key
            for flag in (True, False)]
    assert keys[0] == keys[1]
