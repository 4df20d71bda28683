"""The multi PPO loop: alone it is the fast loop, in a batch each policy is what it is alone, and a
partner pool trained together is a working pool.

Tolerance: the batched matmuls and the hand-written Adam round differently from the fast loop's
Linear layers and torch's fused Adam, so weights agree to about 1e-7 after a few updates; the tests
allow 1e-5 (a real coupling between policies, or a schedule off by one update, moves them by 1e-3
or more).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mesh.agents import make_agent
from mesh.agents.bc_agent import BCAgent
from mesh.agents.ground_truth import pool_agent
from mesh.agents.library import load_bc_policy
from mesh.errors import MeshError
from mesh.learn.ground_truth import partner_config, pool_styles, save_pool, train_pool
from mesh.learn.multi_ppo import PolicyJob, train_many
from mesh.learn.ppo import PPOConfig, train_ppo
from mesh.rollouts.play import play

LAYOUT = "cramped_room"
SMALL = dict(n_envs=8, n_steps=100, n_epochs=2, batch_size=400, horizon=100)
TOL = 1e-5


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))


def _weights(res) -> list[np.ndarray]:
    return [np.asarray(t) for t in res.payload["weights"]]


def _max_diff(a, b) -> float:
    return max(float(np.abs(x - y).max()) for x, y in zip(_weights(a), _weights(b), strict=True))


def _partner_job(j: int, tmp_path, tag: str, **settings) -> PolicyJob:
    """Ground-truth partner j's training (BC start, actor warm-up, hidden utility), small."""
    bc = load_bc_policy("bc_all", LAYOUT, "train")
    cfg = replace(partner_config(LAYOUT, pool_styles()[j], 2400, 5000 + j), **{**SMALL, "actor_warmup_steps": 800,
                                                                              **settings})
    return PolicyJob(LAYOUT, BCAgent(bc, seed=5001 + j), cfg, tmp_path / f"{tag}{j}", bc)


def test_one_policy_alone_follows_the_fast_loop(tmp_path):
    job = _partner_job(0, tmp_path, "m")
    fast = train_ppo(LAYOUT, job.partner, replace(job.config, loop="fast"), tmp_path / "fast", tensorboard=False,
                     init_policy=job.init_policy)
    multi = train_many([_partner_job(0, tmp_path, "m")])[0]
    assert _max_diff(fast, multi) < TOL
    assert [r["return_mean"] for r in multi.curve] == pytest.approx([r["return_mean"] for r in fast.curve], abs=1e-4)
    assert multi.metrics["loop"] == "multi" and multi.metrics["env_steps"] == 2400
    start = load_bc_policy("bc_all", LAYOUT, "train")
    learned = np.abs(_weights(multi)[-1] - start.weights[-1]).max()  # the action head moved away from BC's
    assert learned > 20 * TOL


def test_each_policy_of_a_batch_trains_as_it_would_alone(tmp_path):
    settings = [{}, {"learning_rate": 1e-3, "actor_warmup_steps": 0}, {"ent_coef": 0.05}]
    batch = train_many([_partner_job(j, tmp_path, "b", **s) for j, s in zip((0, 7, 3), settings, strict=True)])
    for i, (j, s) in list(enumerate(zip((0, 7, 3), settings, strict=True)))[1:]:
        alone = train_many([_partner_job(j, tmp_path, "a", **s)])[0]
        assert _max_diff(alone, batch[i]) < TOL
    assert _max_diff(batch[0], batch[1]) > 1e-3  # different partners, seeds and settings give different policies
    assert batch[0].metrics["together"] == 3


def test_a_batch_needs_equal_array_shapes(tmp_path):
    jobs = [PolicyJob(LAYOUT, make_agent("random", None, seed=1), PPOConfig(seed=s, **SMALL, total_steps=800),
                      tmp_path / f"{s}") for s in range(2)]
    jobs[1] = replace(jobs[1], config=replace(jobs[1].config, n_envs=4, batch_size=400))
    with pytest.raises(MeshError, match="n_envs"):
        train_many(jobs)


def test_a_pool_trained_together_loads_and_plays(tmp_path):
    styles = [pool_styles()[0], pool_styles()[6]]  # one cook, one server
    payloads, metrics = train_pool(LAYOUT, styles, 800, together=2, ppo=SMALL)
    save_pool(LAYOUT, styles, payloads, metrics, tmp_path / "lib", "test", 800)
    partner = pool_agent(LAYOUT, name=styles[1]["name"], seed=3, library=tmp_path / "lib")
    roll = play(partner, make_agent("random", None), LAYOUT, 4, seed=0, horizon=60)
    assert [m["together"] for m in metrics] == [2, 2] and all(m["loop"] == "multi" for m in metrics)
    assert roll.soups.shape == (4,)
    assert partner.population.names == [f"gt:{styles[1]['name']}"]


def test_an_interrupted_batch_resumes_from_its_checkpoints(tmp_path, monkeypatch):
    from mesh.learn import multi_ppo

    def jobs():
        return [PolicyJob(LAYOUT, make_agent("random", None, seed=1 + s),
                          PPOConfig(seed=s, **SMALL, total_steps=2400, checkpoint_every=800), tmp_path / f"r{s}")
                for s in range(2)]

    calls = {"n": 0}
    update = multi_ppo.MultiPPO.update

    def failing_update(self):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        update(self)

    monkeypatch.setattr(multi_ppo.MultiPPO, "update", failing_update)
    with pytest.raises(KeyboardInterrupt):
        train_many(jobs())
    monkeypatch.setattr(multi_ppo.MultiPPO, "update", update)
    res = train_many(jobs())
    assert [r.metrics["resumed_from"] for r in res] == [800, 800]
    assert [[row["env_steps"] for row in r.curve] for r in res] == [[800, 1600, 2400]] * 2


def test_the_population_benchmark_times_every_arm_on_the_same_steps():
    from mesh.learn.bench import run_population_bench

    rep = run_population_bench(2, quick=True, n_envs=8, rollouts=1)
    assert set(rep["env_steps_per_s"]) == {"fast", "overlap", "together", "together_2proc"}
    assert rep["timed_env_steps"] == 2 * 128 * 8
    assert all(x > 0 for x in rep["speedup"].values()) and set(rep["speedup_split"]) == {"fast", "overlap"}
