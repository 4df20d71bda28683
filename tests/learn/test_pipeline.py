"""The training pipeline: config errors before training, caching, resume of a killed job, Ray."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest

from mesh.learn.executors import ExecutorError, InlineExecutor, make_executor
from mesh.learn.pipeline import PipelineConfig, PipelineError, library_ppo, ppo_jobs, run_pipeline, validate
from mesh.learn.runners import run_job
from mesh.policies import artifacts

TINY = {"n_envs": 8, "n_steps": 100, "batch_size": 400, "horizon": 100, "checkpoint_every": 800}


def _fake_bc(layout: str, names=("bc_all", "h_proxy"), seed: int = 0) -> None:
    from mesh.policies.bc import BCPolicy

    rng = np.random.default_rng(seed)
    shapes = [(64, 96), (64, 64), (6, 64)]
    for name in names:
        pol = BCPolicy([rng.normal(0, 0.1, s) for s in shapes], [np.zeros(s[0]) for s in shapes], np.zeros(96),
                       np.ones(96), {"hidden": [64, 64]})
        folder = artifacts.artifact_dir("train", layout)
        pol.save(folder / f"{name}.pt")
        artifacts.write_manifest(folder / f"{name}.json", "test", seed, {}, {"hidden": [64, 64]}, kind="bc")


@pytest.fixture
def lib(tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_PRETRAINED", str(tmp_path / "lib"))
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    _fake_bc("cramped_room")
    return tmp_path


def _cfg(steps=1600, layouts=("cramped_room",), **kw) -> PipelineConfig:
    return PipelineConfig(layouts=list(layouts), stages=("ppo",), strategies=False, steps=steps, eval_games=2,
                          ppo=library_ppo(**TINY), command="mesh train --test", **kw)


def test_configuration_errors_before_training(lib):
    from typer.testing import CliRunner

    from mesh.cli import app

    bad = [PipelineConfig(layouts=["no_such_kitchen"]), PipelineConfig(layouts=[]),
           PipelineConfig(layouts=["cramped_room"], stages=("bc", "dance")),
           PipelineConfig(layouts=["cramped_room"], ppo=library_ppo(n_envs=0)),
           PipelineConfig(layouts=["cramped_room"], ppo=library_ppo(reward={"shaping_mode": "everyone"})),
           PipelineConfig(layouts=["cramped_room"], bc={"stay_policy": "sometimes"}),
           PipelineConfig(layouts=["cramped_room"], steps=0)]
    for cfg in bad:
        with pytest.raises(Exception) as info:
            validate(cfg)
        assert isinstance(info.value, (PipelineError, artifacts.MeshError)), cfg
    with pytest.raises(artifacts.MeshError):
        validate(PipelineConfig(layouts=["cramped_room"], protocol="everything"))
    with pytest.raises(ExecutorError):
        make_executor("slurm")
    with pytest.raises(ExecutorError):
        make_executor("local", address="10.0.0.1:6379")
    res = CliRunner().invoke(app, ["train", "--layout", "no_such_kitchen", "--steps", "100"])
    assert res.exit_code == 2 and "unknown layout 'no_such_kitchen'" in res.output  # a usage error, at once
    res = CliRunner().invoke(app, ["train", "--layout", "cramped_room", "--executor", "slurm"])
    assert res.exit_code == 2 and "'slurm' is not one of local, ray" in res.output
    assert not (lib / "cache" / "train").exists()  # nothing started


def test_rerun_skips_finished_jobs_and_writes_manifests(lib):
    first = run_pipeline(_cfg(), InlineExecutor())
    (res,) = first.results
    assert not res["skipped"] and res["metrics"]["env_steps"] == 1600
    folder = artifacts.artifact_dir("train", "cramped_room")
    man = artifacts.read_manifest(folder / "baseline.json")
    assert man["command"] == "mesh train --test" and man["seed"] == 0 and man["kind"] == "ppo"
    assert man["partner"] == "bc_all" and man["config"]["total_steps"] == 1600
    assert "reward_mean_p0" in man["metrics"]["h_proxy"] and "reward_mean_p1" in man["metrics"]["h_proxy"]
    assert (folder / "baseline.pt").is_file() and (folder / "baseline.curve.csv").is_file()
    again = run_pipeline(_cfg(), InlineExecutor())
    assert again.results[0]["skipped"]
    changed = run_pipeline(_cfg(steps=800), InlineExecutor())
    assert not changed.results[0]["skipped"]


def test_killed_job_resumes_from_its_checkpoint(lib, tmp_path):
    (job,) = ppo_jobs(_cfg(steps=400_000), "cramped_room")
    job_file = tmp_path / "job.pkl"
    job_file.write_bytes(pickle.dumps(job))
    code = ("import pickle, sys; from mesh.learn.pipeline import run_job; "
            f"run_job(pickle.loads(open({str(job_file)!r}, 'rb').read()))")
    proc = subprocess.Popen([sys.executable, "-c", code])
    meta = job.workdir / "checkpoint.json"
    deadline = time.monotonic() + 90
    try:
        while not meta.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
    finally:
        proc.kill()
        proc.wait()
    assert meta.exists(), "the job never wrote a checkpoint"
    import json

    import torch

    # the checkpoint's own steps; a kill between writing checkpoint.pt and checkpoint.json leaves the
    # .json one checkpoint behind, and the resume must go on from the .pt
    done = int(torch.load(job.workdir / "checkpoint.pt", weights_only=False)["num_timesteps"])
    assert done >= 800 and json.loads(meta.read_text())["env_steps"] in (done, done - 800)
    # the killed job resumes (run in-process, interrupted again after its first rollout)
    from mesh.learn import ppo as ppo_mod
    from mesh.learn import runners as runners_mod

    seen = {}
    real = ppo_mod.train_ppo

    def spy(*a, **kw):
        prog = kw.get("progress")

        def stop(row):
            seen.setdefault("first", row["env_steps"])
            if prog:
                prog(row)
            raise KeyboardInterrupt

        kw["progress"] = stop
        return real(*a, **kw)

    runners_mod.train_ppo = spy  # the job runner's own binding of train_ppo
    try:
        with pytest.raises(KeyboardInterrupt):
            run_job(job)
    finally:
        runners_mod.train_ppo = real
    assert seen["first"] == done + 800  # the first rollout after the checkpoint, not a fresh start


def test_two_jobs_on_a_local_ray_cluster(lib):
    ray = pytest.importorskip("ray")
    _fake_bc("forced_coordination")
    ex = make_executor("ray")
    try:
        rep = run_pipeline(_cfg(steps=800, layouts=("cramped_room", "forced_coordination")), ex)
        # jobs run at our priority, not Ray's default nice 15 (starved on a busy machine)
        assert ex.run(lambda _job: os.nice(0), [None]) == [os.nice(0)]
    finally:
        ex.close()
    assert not ray.is_initialized()
    assert [r["job"] for r in rep.results] == ["cramped_room/train/baseline", "forced_coordination/train/baseline"]
    assert all(not r["skipped"] and r["metrics"]["env_steps"] == 800 for r in rep.results)
    for lay in ("cramped_room", "forced_coordination"):
        assert artifacts.artifact_path("train", lay, "baseline").is_file()


def test_settings_added_later_keep_old_job_keys_at_their_old_values():
    from mesh.learn.jobs import Job

    conf = {"ppo": {"total_steps": 10, "reward": {"kind": "baseline"}}, "partner": "bc_all"}
    old = Job("ppo", "cramped_room", "train", "baseline", conf, "")
    at_old_values = {"ppo": {**conf["ppo"], "init_actor": "", "actor_warmup_steps": 0,
                             "reward": {"kind": "baseline", "task_reward": False, "theta_scale": 20.0}},
                     "partner": "bc_all"}
    assert Job("ppo", "cramped_room", "train", "baseline", at_old_values, "").key == old.key
    bc_start = {"ppo": {**conf["ppo"], "init_actor": "bc", "actor_warmup_steps": 300_000}, "partner": "bc_all"}
    assert Job("ppo", "cramped_room", "train", "baseline", bc_start, "").key != old.key


def test_library_policies_start_from_their_partners_bc_network_by_default():
    from mesh.learn.pipeline import ppo_config

    pc = ppo_config(PipelineConfig(layouts=["cramped_room"]), "cramped_room")
    assert pc.init_actor == "bc" and pc.actor_warmup_steps > 0
    assert ppo_config(PipelineConfig(layouts=["cramped_room"], ppo=library_ppo(init_actor="")), "cramped_room").init_actor == ""


def test_ppo_seeds_train_seeded_policies_that_agents_load_by_train_seed(lib):
    from mesh.agents.library import load
    from mesh.policies.ppo import PPOPolicy

    cfg = _cfg(ppo_seeds=[0, 2])
    cfg.ppo.actor_warmup_steps = 0  # let the actors leave their common BC start at once
    report = run_pipeline(cfg, InlineExecutor())
    assert [r["job"] for r in report.results] == ["cramped_room/train/baseline", "cramped_room/train/baseline-s2"]
    folder = artifacts.artifact_dir("train", "cramped_room")
    assert artifacts.read_manifest(folder / "baseline-s2.json")["config"]["seed"] == 2
    s0, s2 = load("baseline", "cramped_room"), load("baseline", "cramped_room", train_seed=2)
    obs = np.random.default_rng(0).random((8, 96), dtype=np.float32)
    assert isinstance(s2.policy, PPOPolicy) and not np.allclose(s0.policy.probs(obs), s2.policy.probs(obs))
    with pytest.raises(artifacts.ArtifactError, match="--ppo-seed 1"):
        load("baseline", "cramped_room", train_seed=1)
    from mesh.evaluate.harness import evaluate

    pooled = evaluate("baseline", "h_proxy", "cramped_room", games=3, horizon=50, train_seeds=(0, 2))
    assert pooled["games"] == 6 and pooled["train_seeds"] == [0, 2] and len(pooled["seed_soups_means"]) == 2
    assert pooled["soups_mean"] == pytest.approx(np.mean(pooled["seed_soups_means"]))
    with pytest.raises(PipelineError, match="distinct"):
        validate(_cfg(ppo_seeds=[1, 1]))
    from mesh.experiments.library_report import ppo_table

    rows = [r for r in ppo_table(artifacts.pretrained_root()).splitlines() if "| cramped_room | baseline |" in r]
    assert [r.split(" | ")[3] for r in rows] == ["0", "2"] and all("| bc | 0.0M |" in r for r in rows)


def test_together_trains_a_batch_in_one_job_as_each_alone(lib, tmp_path, monkeypatch):
    """`--together 2` over three PPO seeds: two batches (2 + 1), each policy what it trains to
    alone (up to float rounding), manifests saying how many trained together; a rerun skips all."""
    def batched() -> PipelineConfig:
        cfg = _cfg(ppo_seeds=[0, 1, 2], together=2, eval_every=0)
        cfg.ppo.actor_warmup_steps = 0
        return cfg

    report = run_pipeline(batched(), InlineExecutor())
    assert sorted(r["job"] for r in report.results) == ["cramped_room/train/baseline", "cramped_room/train/baseline-s1",
                                                        "cramped_room/train/baseline-s2"]
    assert not any(r["skipped"] for r in report.results)
    assert sorted(r["metrics"]["together"] for r in report.results) == [1, 2, 2]
    folder = artifacts.artifact_dir("train", "cramped_room")
    man = artifacts.read_manifest(folder / "baseline-s1.json")
    assert "loop" not in man["config"] and man["metrics"]["together"] == 2 and "h_proxy" in man["metrics"]
    together = artifacts.load_model(folder / "baseline-s1.pt")
    again = run_pipeline(batched(), InlineExecutor())
    assert all(r["skipped"] for r in again.results)
    # the same job alone, into another library
    monkeypatch.setenv("MESH_PRETRAINED", str(tmp_path / "lib_alone"))
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache_alone"))
    _fake_bc("cramped_room")
    alone_cfg = _cfg(ppo_seeds=[1], eval_every=0)
    alone_cfg.ppo = replace(alone_cfg.ppo, actor_warmup_steps=0)
    run_pipeline(alone_cfg, InlineExecutor())
    alone = artifacts.load_model(artifacts.artifact_dir("train", "cramped_room") / "baseline-s1.pt")
    for a, b in zip(together["weights"] + together["biases"], alone["weights"] + alone["biases"], strict=True):
        assert np.abs(a.numpy() - b.numpy()).max() < 1e-4
    with pytest.raises(PipelineError, match="--eval-every 0"):
        validate(_cfg(together=2))
