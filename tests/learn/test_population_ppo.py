"""popgen: PPO from the baseline's actor against a chef population."""

from __future__ import annotations

import numpy as np


def test_finetuning_starts_from_the_baselines_actor(tmp_path):
    """During the critic-only warm-up the actor does not move: after one rollout the exported
    policy acts exactly as the baseline it started from."""
    from mesh.agents.library import load
    from mesh.learn.population_ppo import train_popgen
    from mesh.policies.population import load_population
    from mesh.policies.ppo import PPOPolicy

    chefs = load_population("cramped_room")  # any population serves as the partners here
    payload, metrics = train_popgen("cramped_room", chefs, 128 * 400, 0, tmp_path, log=lambda *_: None)
    assert metrics["env_steps"] == 128 * 400 and len(metrics["partners"]) == len(chefs)
    obs = np.random.default_rng(0).random((50, 96)).astype(np.float32) * 3
    base = load("baseline", "cramped_room").policy
    assert np.allclose(PPOPolicy.from_payload(payload).probs(obs), base.probs(obs), atol=1e-5)
