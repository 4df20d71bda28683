"""Running one training job of each kind (BC, population, IRL, PPO), in any process.

:func:`run_job` skips a job that is done (:func:`mesh.learn.jobs.is_done`), runs it otherwise and
stamps it; new artefacts go to the job's output library (``Job.out``). A PPO job checkpoints into
its work folder and a rerun of a killed job resumes there; it is then evaluated with ``h_proxy``
in both positions.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

from mesh.agents.library import load
from mesh.agents.ppo_agent import PPOAgent
from mesh.errors import ArtifactError
from mesh.learn.bc import BCConfig
from mesh.learn.bc_library import train_bc_models
from mesh.learn.irl import IRLConfig, fit_strategy_rewards
from mesh.learn.jobs import Job, _expected_names, _mark_done, _name_done, _stamp_path, is_done
from mesh.learn.population import population_config, train_population
from mesh.learn.ppo import PolicyJob, PPOConfig, train_many, train_ppo
from mesh.paths import atomic_write_text
from mesh.policies import artifacts
from mesh.policies.population import NAME
from mesh.policies.ppo import PPOPolicy
from mesh.rollouts.play import play

# Carroll et al. 2019 PPO_BC + H_proxy (20 per soup, 400 steps), agent in position 0 / 1.
CARROLL_PPO_BC = {"cramped_room": (156.4, 163.9), "asymmetric_advantages": (72.6, 178.8),
                  "coordination_ring": (126.4, 129.8), "forced_coordination": (58.9, 76.9),
                  "counter_circuit": (69.5, 57.6)}


def run_job(job: Job) -> dict[str, Any]:
    """Run one job (in any process); returns {"job", "skipped", "metrics", "seconds"}."""
    return _run_job(job)


def _run_job(job: Job) -> dict[str, Any]:
    if is_done(job):
        stamp = _stamp_path(job)
        metrics = json.loads(stamp.read_text()).get("metrics", {}) if stamp.is_file() else {}
        return {"job": job.label, "skipped": True, "metrics": metrics, "seconds": 0.0}
    t0 = time.perf_counter()
    runner = {"bc": _run_bc, "irl": _run_irl, "ppo": _run_ppo, "population": _run_population}[job.kind]
    outputs, metrics = runner(job)
    _mark_done(job, outputs, metrics)
    return {"job": job.label, "skipped": False, "metrics": metrics, "seconds": round(time.perf_counter() - t0, 1)}


def _run_bc(job: Job) -> tuple[list[Path], dict]:
    conf = dict(job.config["bc"])
    conf["hidden"] = tuple(conf["hidden"])
    missing = tuple(n for n in _expected_names(job) if not _name_done(job, n))
    res = train_bc_models(job.layout, job.protocol, BCConfig(**conf), assignments=job.config["assignments"] or {},
                          command=job.command, names=missing, log=lambda *a: None, out_root=job.out)
    outs = [artifacts.artifact_path(job.protocol, job.layout, n, library=job.out) for n in _expected_names(job)]
    return outs, {n: {"bc_bc_soups": m.get("bc_bc_soups", {}).get("soups_mean")} for n, m in res.items()}


def _run_population(job: Job) -> tuple[list[Path], dict]:
    conf = dict(job.config["population"]["bc"])
    conf["hidden"] = tuple(conf["hidden"])
    cfg = BCConfig(**conf)
    if population_config(job.layout, cfg, library=job.out) != job.config["population"]:
        raise ArtifactError(f"{job.label}: bc_all or the test split changed after planning; rerun `mesh train`.")
    metrics = train_population(job.layout, cfg, command=job.command, log=lambda *a: None, library=job.out)
    return ([artifacts.artifact_path(job.protocol, job.layout, NAME, s, job.out) for s in (".pt", ".json")],
            metrics["summary"])


def _run_irl(job: Job) -> tuple[list[Path], dict]:
    res = fit_strategy_rewards(job.layout, job.protocol, assignments=job.config["assignments"],
                               config=IRLConfig(**job.config["irl"]), command=job.command, log=lambda *a: None,
                               out_root=job.out)
    return ([artifacts.artifact_path(job.protocol, job.layout, "irl_theta", ".json", job.out)],
            {"theta_unit": res["theta_unit"]})


def _progress_writer(job: Job, total: int):
    path = job.workdir / "progress.json"

    def write(row: dict) -> None:
        atomic_write_text(path, json.dumps({"env_steps": row["env_steps"], "total": total,
                                            "soups_mean": row["soups_mean"]}))
    return write


def _ppo_partner(job: Job, config: PPOConfig):
    return load(job.config["partner"].replace("bc_", "bc:") if job.config["partner"] != "bc_all" else "bc_all",
                job.layout, protocol=job.protocol, seed=config.seed + 1, library=job.out)


def _run_ppo(job: Job) -> tuple[list[Path], dict]:
    config = PPOConfig.from_dict(job.config["ppo"])
    partner = _ppo_partner(job, config)
    games = job.config["eval_games"] or 50
    every = job.config.get("eval_every", 0)

    def check(payload: dict) -> tuple[float, float]:
        ev = evaluate_policy(payload, job.layout, job.protocol, games, config.seed + 17, job.out)
        return ev["reward_mean_p0"], ev["reward_mean_p1"]

    res = train_ppo(job.layout, partner, config, job.workdir, progress=_progress_writer(job, config.total_steps),
                    evaluate=check if every else None, eval_every=max(every, 1))
    return _save_ppo(job, config, res)


def run_ppo_batch(jobs: list[Job]) -> list[dict[str, Any]]:
    """Train the PPO jobs of a batch together in this process (:func:`mesh.learn.ppo.train_many`,
    no ``h_proxy`` checks during training), then save and stamp each as :func:`run_job` does; a job
    that is done is skipped. Each result's ``seconds`` is the batch's wall time."""
    out = {i: _run_job(job) for i, job in enumerate(jobs) if is_done(job)}
    todo = [(i, job) for i, job in enumerate(jobs) if i not in out]
    if todo:
        t0 = time.perf_counter()
        configs = [PPOConfig.from_dict(job.config["ppo"]) for _, job in todo]
        writers = [_progress_writer(job, cfg.total_steps) for (_, job), cfg in zip(todo, configs, strict=True)]
        policies = [PolicyJob(job.layout, _ppo_partner(job, cfg), cfg, job.workdir)
                    for (_, job), cfg in zip(todo, configs, strict=True)]
        results = train_many(policies, progress=lambda j, row: writers[j](row))
        for (i, job), cfg, res in zip(todo, configs, results, strict=True):
            outputs, metrics = _save_ppo(job, cfg, res)
            _mark_done(job, outputs, metrics)
            out[i] = {"job": job.label, "skipped": False, "metrics": metrics,
                      "seconds": round(time.perf_counter() - t0, 1)}
    return [out[i] for i in range(len(jobs))]


def _save_ppo(job: Job, config: PPOConfig, res) -> tuple[list[Path], dict]:
    """The trained policy, its curve and manifest into the job's library; the final h_proxy games."""
    metrics = dict(res.metrics)
    metrics["time_to_carroll_s"] = time_to_target(res.curve, job.layout)
    if job.config["eval_games"] > 0:
        metrics["h_proxy"] = evaluate_policy(res.payload, job.layout, job.protocol, job.config["eval_games"],
                                             config.seed, job.out)
    folder = artifacts.artifact_dir(job.protocol, job.layout, job.out)
    pt = artifacts.save_model(folder / f"{job.name}.pt", res.payload)
    curve = folder / f"{job.name}.curve.csv"
    shutil.copyfile(job.workdir / "curve.csv", curve)
    artifacts.write_manifest(folder / f"{job.name}.json", job.command, config.seed, metrics, config.to_dict(),
                             kind="ppo", layout=job.layout, protocol=job.protocol, name=job.name,
                             partner=job.config["partner"], config_key=job.key)
    return [pt, folder / f"{job.name}.json"], metrics


def time_to_target(curve: list[dict], layout: str) -> float | None:
    """Training wall seconds until the h_proxy checks first met Carroll's PPO_BC in both positions."""
    target = CARROLL_PPO_BC.get(layout)
    if not target:
        return None
    for row in curve:
        if row.get("eval_p0", -1) >= target[0] and row.get("eval_p1", -1) >= target[1]:
            return round(row["wall_s"], 1)
    return None


def evaluate_policy(payload: dict, layout: str, protocol: str, games: int, seed: int,
                    library: str | None = None) -> dict[str, Any]:
    """``reward_mean`` (20 per soup, 400 steps) of a PPO payload with ``h_proxy`` (of the output library
    ``library`` first) in both positions."""
    pol = PPOPolicy.from_payload(payload)
    out: dict[str, Any] = {"games": games}
    target = CARROLL_PPO_BC.get(layout)
    for idx in (0, 1):
        roll = play(PPOAgent(pol, seed=seed), load("h_proxy", layout, protocol=protocol, seed=seed + 1, library=library), layout,
                    games, seed=seed + 7919 * idx, agent_index=idx)
        out[f"reward_mean_p{idx}"] = float(roll.total_reward.mean())
        if target:
            out[f"carroll_p{idx}"] = target[idx]
    if target:
        out["beats_carroll"] = bool(out["reward_mean_p0"] >= target[0] and out["reward_mean_p1"] >= target[1])
    return out
