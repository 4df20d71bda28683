"""The overlap PPO loop: its update is FastPPO's, and a run does not depend on which process
computed the critic's part of each minibatch."""

from __future__ import annotations

import functools

import numpy as np
import torch

from mesh.agents import make_agent
from mesh.learn import overlap_ppo
from mesh.learn.fast_ppo import FastPPO
from mesh.learn.ppo import PPOConfig, train_ppo
from mesh.learn.shaping import RewardConfig, TrainingReward
from mesh.learn.vecenv import OvercookedVecEnv

LAYOUT = "cramped_room"
SMALL = dict(total_steps=3200, n_envs=16, n_steps=100, n_epochs=2, batch_size=400, horizon=100, loop="overlap",
             reward=RewardConfig(shaping_horizon=1e9))


def test_overlap_update_equals_fast_update_whoever_computes_the_critic(tmp_path):
    cfg = PPOConfig(**SMALL)
    venv = OvercookedVecEnv(LAYOUT, make_agent("random", None, seed=1), TrainingReward(cfg.reward), n_envs=16,
                            horizon=100, seed=0)
    trainer = overlap_ppo.OverlapPPO(venv, cfg, cfg.total_steps, helper="always")
    try:
        # the worker computes every critic part of the first update, the learner every one of the
        # second (one update behind: its weights differ from 1)
        for k, helper in enumerate(("always", "never")):
            trainer.helper = helper
            trainer.request()
            trainer.receive()
            trainer.prepare()
            ckpt = tmp_path / f"{k}.pt"
            ckpt.write_bytes(trainer.state_bytes())
            stats = trainer.update()
            shared = [p.detach().clone() for p in trainer.model.parameters()]
            trainer.load_state(ckpt)
            assert FastPPO.update(trainer) == stats
            assert all(torch.equal(a, b) for a, b in zip(shared, trainer.model.parameters(), strict=True))
        assert trainer.critic_parts == [2 * 4, 2 * 4]  # epochs x minibatches each
    finally:
        trainer.close()


def test_overlap_runs_repeat_exactly_whoever_helps(tmp_path, monkeypatch):
    cfg = PPOConfig(seed=0, actor_warmup_steps=1600, **SMALL)  # both phases: critic alone, then both nets
    weights = []
    for helper in ("never", "always", "auto"):
        monkeypatch.setattr(overlap_ppo, "OverlapPPO", functools.partial(overlap_ppo.OverlapPPO, helper=helper))
        run = train_ppo(LAYOUT, make_agent("random", None, seed=1), cfg, tmp_path / helper, tensorboard=False)
        weights.append([np.asarray(w) for w in run.payload["weights"]])
    for other in weights[1:]:
        assert all(np.array_equal(a, b) for a, b in zip(weights[0], other, strict=True))
