"""Job keys: the shipped library is the cache, reporting settings are not part of a key, and a refit
of one layout's strategies makes exactly that layout's affected jobs due."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from mesh.env.layout import STUDY_LAYOUTS
from mesh.learn.jobs import is_done, teams_digest
from mesh.learn.pipeline import PipelineConfig, bc_job, irl_job, library_ppo, ppo_jobs
from mesh.strategy.artefacts import committed_results_dir

SEEDS = [0, 1, 2]


def _jobs(protocol: str = "train", **kw):
    out = []
    for lay in STUDY_LAYOUTS:
        cfg = PipelineConfig(layouts=[lay], protocol=protocol, ppo_seeds=SEEDS if protocol == "train" else [0], **kw)
        out += [bc_job(cfg, lay), irl_job(cfg, lay), *ppo_jobs(cfg, lay)]
    return out


@pytest.fixture
def clean_cache(tmp_path, monkeypatch):
    monkeypatch.delenv("MESH_PRETRAINED", raising=False)
    monkeypatch.delenv("MESH_LIBRARY_OUT", raising=False)
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    return tmp_path


def test_shipped_library_satisfies_every_default_job(clean_cache):
    jobs = _jobs("train") + _jobs("all")
    assert len(jobs) == 98
    assert [j.label for j in jobs if not is_done(j)] == []


def test_an_older_config_naming_its_loop_keys_as_today(clean_cache):
    """Configs saved before the one PPO loop carry ``loop``; it is not part of a key, so their
    jobs (and the shipped library's manifests) keep their keys."""
    from dataclasses import replace

    jobs = [j for j in _jobs("train") if j.kind == "ppo"]
    assert all("loop" not in j.config["ppo"] for j in jobs)
    older = [replace(j, config={**j.config, "ppo": {**j.config["ppo"], "loop": "overlap"}}) for j in jobs]
    assert [j.key for j in older] == [j.key for j in jobs]
    assert all(is_done(j) for j in older)


def test_reporting_settings_are_not_part_of_a_key(clean_cache):
    a = {j.label: j.key for j in _jobs("train")}
    b = {j.label: j.key for j in _jobs("train", eval_every=123_456, eval_games=3)}
    assert a == b
    c = {j.label: j.key for j in _jobs("train", seed=5, ppo=library_ppo(ent_coef=0.05))}  # real settings do change them
    assert all(c[k] != a[k] for k in a)


def test_changed_clusters_retrain_exactly_the_affected_jobs(clean_cache, monkeypatch):
    results = clean_cache / "strategies"
    shutil.copytree(committed_results_dir(), results)
    path = results / "train" / "forced_coordination.json"
    doc = json.loads(path.read_text())
    team = next(t for t, s in sorted(doc["assignments"].items()) if s == 0)
    doc["assignments"][team] = 1  # one team moves from strategy 0 to strategy 1
    path.write_text(json.dumps(doc))
    monkeypatch.setenv("MESH_STRATEGY_RESULTS", str(results))
    due = sorted(j.label for j in _jobs("train") if not is_done(j))
    expected = ["forced_coordination/train/bc", "forced_coordination/train/irl_theta"] + [
        f"forced_coordination/train/strategy_{k}{'' if s == 0 else f'-s{s}'}" for k in (0, 1) for s in SEEDS]
    assert due == sorted(expected)
    assert teams_digest(doc["assignments"], 2) == teams_digest(
        json.loads((committed_results_dir() / "train" / "forced_coordination.json").read_text())["assignments"], 2)


def test_mesh_train_reuses_the_shipped_library_and_writes_nothing(clean_cache):
    out = subprocess.run([sys.executable, "-m", "mesh", "train", "--layout", "cramped_room", "--protocol", "train",
                          "--no-progress"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    # bc, population, irl, baseline, strategy_0, strategy_1: every one from the shipped library
    assert "6 of 6 jobs taken from the library" in out.stdout and "nothing new to train" in out.stdout
    assert not (clean_cache / "cache" / "library").exists()


def test_the_output_library_travels_in_the_job_not_the_environment(clean_cache):
    import os

    from mesh.policies import artifacts

    lib = clean_cache / "lib"
    plain = bc_job(PipelineConfig(layouts=["cramped_room"]), "cramped_room")
    job = bc_job(PipelineConfig(layouts=["cramped_room"], out=lib), "cramped_room")
    assert job.out == str(lib.resolve()) and plain.out is None
    assert job.key == plain.key  # where an artefact is written is not what it is
    assert not any(k.endswith("LIBRARY_OUT") for k in job.env)
    default = clean_cache / "cache" / "library"
    assert artifacts.output_root() == default
    assert artifacts.output_root(job.out) == lib.resolve()
    assert artifacts.library_roots(job.out)[0] == lib.resolve()
    assert artifacts.artifact_dir("train", "cramped_room", job.out) == lib.resolve() / "train" / "cramped_room"
    assert artifacts.output_root() == default and not any("LIBRARY" in k for k in os.environ)
    assert not hasattr(artifacts, "writing_to")  # no folder is left set for the code a job calls
