"""The training pipeline of the policy library (paper Algorithm 1): BC -> IRL -> PPO, per layout.

Three waves of independent jobs, each run by an executor (:mod:`mesh.learn.executors`):

1. ``bc``: ``bc_all``, ``h_proxy`` and ``bc_<k>`` of a layout (:func:`mesh.learn.bc_library.train_bc_models`),
   then (protocol train) the held-out population (:func:`mesh.learn.population.train_population`);
2. ``irl``: θ_k of every strategy k (:func:`mesh.learn.irl.fit_strategy_rewards`);
3. ``ppo``: ``baseline`` (partner ``bc_all``, Carroll's reward) and ``strategy_<k>`` (partner
   ``bc_<k>``, reward 20 per soup + θ̂_kᵀφ with θ_k rescaled to largest weight 5 + the annealed
   shaping: :data:`STRATEGY_REWARD`), each evaluated with ``h_proxy`` in both positions.

This module plans the jobs (:class:`PipelineConfig` -> :func:`bc_job`, :func:`irl_job`,
:func:`ppo_jobs`, ...), checks every setting before anything trains (:func:`validate`) and runs the
waves (:func:`run_pipeline`). What a job is, its key and when it is done: :mod:`mesh.learn.jobs`
(a job whose artefacts carry its key, in the output library or the shipped one, is skipped; BC and
IRL artefacts are also checked against the teams they record having been trained on, so refitting
one layout's strategies retrains exactly that layout's affected jobs). Running one job:
:mod:`mesh.learn.runners`.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from mesh.env.layout import imported_layout_names, layout_names
from mesh.errors import ArtifactError, MeshError
from mesh.learn.bc import BCConfig
from mesh.learn.figures import finish_panel, layout_panels, save_figure
from mesh.learn.irl import IRLConfig
from mesh.learn.jobs import Job, _normalise, is_done, teams_digest
from mesh.learn.population import population_config
from mesh.learn.ppo import SHARED, PPOConfig, batches, read_curve
from mesh.learn.runners import run_job, run_ppo_batch
from mesh.learn.shaping import RewardConfig
from mesh.policies import artifacts
from mesh.strategy import load_assignments

STAGES = ("bc", "irl", "ppo")
# Environment steps per layout. From a BC-initialised actor (DEFAULT_PPO) 4M steps beat Carroll et
# al.'s figures everywhere (seed 0 with h_proxy: counter circuit 92.4 / 98.8, coordination ring
# 181.0 / 190.4; docs/training.md).
DEFAULT_STEPS = {"cramped_room": 4_000_000, "asymmetric_advantages": 4_000_000, "coordination_ring": 4_000_000,
                 "forced_coordination": 4_000_000, "counter_circuit": 4_000_000}
# PPO settings of every library policy unless --ppo overrides them: the actor starts as the training
# partner's BC network (bc_all for the baseline, bc_<k> for strategy k) and only the critic learns
# for the first 300k steps. From a random actor, counter circuit's learner hardly ever found cooking
# (24.6 / 26.6 with h_proxy after 14M steps); from BC it beat Carroll et al.'s figure after 2M.
DEFAULT_PPO = {"init_actor": "bc", "actor_warmup_steps": 300_000}


def library_ppo(**settings: Any) -> PPOConfig:
    """The PPO settings of every library policy: :class:`PPOConfig`'s defaults, :data:`DEFAULT_PPO`, then
    ``settings``. Each job takes its steps, seed and reward from the plan (:func:`ppo_config`)."""
    return PPOConfig(**{**DEFAULT_PPO, **settings})
# The user-facing overrides a job takes to the process that runs it (a Ray worker may run elsewhere).
_ENV_KEYS = ("MESH_CACHE", "MESH_PRETRAINED", "MESH_STRATEGY_RESULTS", "MESH_DATA")


class PipelineError(MeshError):
    """A training plan cannot run (bad layout, protocol, stage or setting)."""


@dataclass
class PipelineConfig:
    """What ``mesh train`` runs, built from its options and handed as it is to every job's plan.

    ``ppo`` holds the PPO settings of every policy (:func:`library_ppo`); each job's ``total_steps``
    (``steps``, ``strategy_steps``, else :data:`DEFAULT_STEPS`), ``seed`` (``ppo_seeds``) and reward kind
    come from the plan, its other reward settings from ``ppo.reward``. ``out`` is the output library.
    """

    layouts: list[str]
    protocol: str = "train"
    stages: tuple[str, ...] = STAGES
    strategies: bool = True  # also train strategy_<k> (needs strategy assignments)
    baseline: bool = True  # train the PPO_BC baseline
    steps: int | None = None  # PPO env steps (default: DEFAULT_STEPS per layout)
    strategy_steps: int | None = None  # PPO env steps of the strategy policies (default: as the baseline)
    seed: int = 0
    ppo_seeds: list[int] | None = None  # PPO training seeds (default [seed]); seed s > 0 names "<name>-s<s>"
    eval_games: int = 100  # h_proxy games per position after training (0: none)
    eval_every: int = 500_000  # env steps between h_proxy checks during PPO (curve eval_p0/p1; 0: none)
    ppo: PPOConfig = field(default_factory=library_ppo)  # the PPO settings of every policy
    bc: dict[str, Any] = field(default_factory=dict)  # overrides of BCConfig fields
    irl: dict[str, Any] = field(default_factory=dict)  # overrides of IRLConfig fields
    command: str = ""
    out: Path | None = None  # the library new artefacts go to (None: the default; see policies.artifacts)
    together: int = 1  # PPO policies trained together in one job (mesh.learn.ppo; 1: one per job)




# The strategy policies' reward: the task's soup value (20 per soup) plus θ_kᵀφ with θ_k rescaled so
# that its largest absolute weight is 5 (Carroll's shaping size), plus the annealed shaping.
STRATEGY_REWARD = {"task_reward": True, "theta_scale": 5.0}




# ---- configs and validation ---------------------------------------------------------------------



def bc_config(cfg: PipelineConfig):
    return _build(BCConfig, {"seed": cfg.seed, **cfg.bc}, "BC")


def irl_config(cfg: PipelineConfig):
    return _build(IRLConfig, {"seed": cfg.seed, **cfg.irl}, "IRL")


def ppo_config(cfg: PipelineConfig, layout: str, reward: dict[str, Any] | None = None,
               seed: int | None = None) -> PPOConfig:
    """One job's PPO settings: ``cfg.ppo`` with the layout's steps, the seed and the job's reward."""
    rew = {**asdict(cfg.ppo.reward), **(reward or {})}
    strategy = rew.get("kind") == "strategy"
    steps = (cfg.strategy_steps if strategy else None) or cfg.steps or DEFAULT_STEPS.get(layout, 4_000_000)
    try:
        return replace(cfg.ppo, total_steps=int(steps), seed=int(cfg.seed if seed is None else seed),
                       reward=RewardConfig(**rew))
    except (TypeError, ValueError) as exc:
        raise PipelineError(f"bad PPO setting ({exc}).") from None


def ppo_seeds(cfg: PipelineConfig) -> list[int]:
    """The PPO training seeds of a plan (``--ppo-seed``; default the plan's seed)."""
    return [int(s) for s in cfg.ppo_seeds] if cfg.ppo_seeds else [int(cfg.seed)]


def _build(cls, kwargs: dict[str, Any], what: str):
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise PipelineError(f"bad {what} setting ({exc}).") from None
    except ValueError as exc:
        raise PipelineError(f"bad {what} setting: {exc}") from None


def validate(cfg: PipelineConfig) -> None:
    """Every check that can fail before training: layouts, protocol, stages, and all configs."""
    artifacts.check_protocol(cfg.protocol)
    if not cfg.layouts:
        raise PipelineError("no layout to train; give --layout NAME or --all.")
    known = set(layout_names()) | set(imported_layout_names())  # imported: `mesh data import --study`
    for lay in cfg.layouts:
        if lay not in known:
            raise PipelineError(f"unknown layout '{lay}'; known layouts: {', '.join(sorted(known))}.")
    for st in cfg.stages:
        if st not in STAGES:
            raise PipelineError(f"unknown stage '{st}'; stages are {', '.join(STAGES)}.")
    for name in ("steps", "strategy_steps"):
        if getattr(cfg, name) is not None and getattr(cfg, name) < 1:
            raise PipelineError(f"--{name.replace('_', '-')} must be at least 1.")
    seeds = ppo_seeds(cfg)
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise PipelineError(f"PPO seeds must be distinct and at least 0, got {seeds}.")
    if cfg.eval_games < 0:
        raise PipelineError("--eval-games must be at least 0.")
    if cfg.together < 1:
        raise PipelineError(f"--together must be at least 1, got {cfg.together}.")
    if cfg.together > 1 and cfg.eval_every > 0:
        raise PipelineError("--together trains without h_proxy checks during training; add --eval-every 0.")
    if "bc" in cfg.stages:
        bc_config(cfg)
    if "irl" in cfg.stages and cfg.strategies:
        irl_config(cfg)
    if "ppo" in cfg.stages:
        for lay in cfg.layouts:
            ppo_config(cfg, lay).validate()
            if cfg.strategies:
                ppo_config(cfg, lay, {"kind": "strategy", "theta": [1.0] * 6}).validate()






def assignments(layout: str, protocol: str) -> dict[str, int] | None:
    """Team -> strategy of a layout from :mod:`mesh.strategy`, or None when there is none."""
    try:
        return load_assignments(layout, protocol)
    except (MeshError, OSError, KeyError, ValueError):
        return None


# ---- planning -----------------------------------------------------------------------------------

def _env() -> dict[str, str]:
    return {k: os.environ[k] for k in _ENV_KEYS if k in os.environ}


def _out(cfg: PipelineConfig) -> str | None:
    return None if cfg.out is None else str(Path(cfg.out).resolve())


def bc_job(cfg: PipelineConfig, layout: str) -> Job:
    assign = assignments(layout, cfg.protocol) if cfg.strategies else None
    conf = {"bc": _normalise(asdict(bc_config(cfg))), "assignments": assign}
    return Job("bc", layout, cfg.protocol, "bc", conf, cfg.command, _env(), _out(cfg))


def population_job(cfg: PipelineConfig, layout: str) -> Job | None:
    """The held-out population of a layout (protocol train only; planned once ``bc_all`` exists):
    keyed by the BC config, ``bc_all``'s fingerprint and the test-split trial ids."""
    if cfg.protocol != "train":
        return None

    conf = {"population": population_config(layout, bc_config(cfg), library=cfg.out)}
    return Job("population", layout, cfg.protocol, "population", conf, cfg.command, _env(), _out(cfg))


def irl_job(cfg: PipelineConfig, layout: str) -> Job | None:
    assign = assignments(layout, cfg.protocol)
    if not assign:
        return None
    conf = {"irl": _normalise(asdict(irl_config(cfg))), "assignments": assign,
            "partner": artifacts.fingerprint(layout, cfg.protocol, "bc_all", cfg.out)}
    return Job("irl", layout, cfg.protocol, "irl_theta", conf, cfg.command, _env(), _out(cfg))


def ppo_jobs(cfg: PipelineConfig, layout: str) -> list[Job]:
    """The PPO jobs of a layout, made after BC and IRL have run (their outputs are in the configs):
    the baseline and every strategy policy, once per PPO seed."""
    thetas: dict[str, list[float]] = {}
    assign = assignments(layout, cfg.protocol) if cfg.strategies else None
    if assign:
        path = artifacts.artifact_path(cfg.protocol, layout, "irl_theta", ".json", cfg.out)
        if path.is_file():
            thetas = artifacts.read_manifest(path).get("theta", {})
    jobs = []
    for seed in ppo_seeds(cfg):
        if cfg.baseline:
            jobs.append(_ppo_job(cfg, layout, "baseline", "bc_all", {"kind": "baseline"}, seed))
        for k in sorted(thetas, key=int):
            jobs.append(_ppo_job(cfg, layout, f"strategy_{k}", f"bc_{k}",
                                 {"kind": "strategy", "theta": [float(v) for v in thetas[k]], **STRATEGY_REWARD},
                                 seed, teams_digest(assign, int(k))))
    return jobs


def _ppo_job(cfg: PipelineConfig, layout: str, name: str, partner: str, reward: dict, seed: int,
             digest: str | None = None) -> Job:
    name = artifacts.seeded_name(name, seed)
    pc = ppo_config(cfg, layout, reward, seed)
    conf = {"ppo": _normalise(pc.to_dict()), "partner": partner,
            "partner_id": artifacts.fingerprint(layout, cfg.protocol, partner, cfg.out), "eval_games": cfg.eval_games,
            "eval_every": cfg.eval_every}
    if digest is not None:  # strategy policies: the teams their partner and reward come from
        conf["teams_digest"] = digest
    return Job("ppo", layout, cfg.protocol, name, conf, cfg.command, _env(), _out(cfg))


def ppo_batches(jobs: list[Job], together: int) -> list[list[Job]]:
    """PPO jobs in batches of at most ``together`` that can train in one process: jobs whose
    :data:`mesh.learn.ppo.SHARED` settings are equal, in plan order."""
    groups: dict[str, list[Job]] = {}
    for job in jobs:
        key = json.dumps([job.config["ppo"].get(name) for name in SHARED], default=list)
        groups.setdefault(key, []).append(job)
    return [b for group in groups.values() for b in batches(group, together)]


# ---- caching ------------------------------------------------------------------------------------















# ---- running one job ------------------------------------------------------------------------------



















# ---- the whole pipeline ------------------------------------------------------------------------------

@dataclass
class PipelineReport:
    results: list[dict[str, Any]]
    seconds: float
    notes: list[str]

    def to_dict(self) -> dict[str, Any]:
        return {"results": self.results, "seconds": round(self.seconds, 1), "notes": self.notes}


def run_pipeline(cfg: PipelineConfig, executor, progress=None) -> PipelineReport:
    """Validate, then run the BC, IRL and PPO waves; ``progress`` is a :class:`Progress`-like sink.
    New artefacts go to ``cfg.out`` (None: the default output library; each job carries it as ``Job.out``)."""
    validate(cfg)
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    notes: list[str] = []

    def wave(jobs: list[Job], together: int = 1) -> None:
        if not jobs:
            return
        if progress is not None:
            progress.start(jobs, is_done)
        poll = progress.poll if progress is not None else None
        if together > 1:
            done = [is_done(job) for job in jobs]  # read once: a skipped job takes no place in a batch
            out = [run_job(job) for job, d in zip(jobs, done, strict=True) if d]  # skipped at once
            todo = [job for job, d in zip(jobs, done, strict=True) if not d]
            batched = executor.run(run_ppo_batch, ppo_batches(todo, together), poll=poll)
            out += [res for batch in batched for res in batch]
        else:
            out = executor.run(run_job, jobs, poll=poll)
        if progress is not None:
            progress.finish(out)
        results.extend(out)

    if "bc" in cfg.stages:
        wave([bc_job(cfg, lay) for lay in cfg.layouts])
        # the held-out population fine-tunes bc_all, so it is planned after bc_all is final
        wave([j for j in (population_job(cfg, lay) for lay in cfg.layouts) if j is not None])
    if "irl" in cfg.stages and cfg.strategies:
        jobs = []
        for lay in cfg.layouts:
            job = irl_job(cfg, lay)
            if job is None:
                notes.append(f"{lay}: no strategy assignments (run `mesh strategies fit`); baseline only.")
            else:
                jobs.append(job)
        wave(jobs)
    if "ppo" in cfg.stages:
        jobs = []
        for lay in cfg.layouts:
            if not artifacts.artifact_path(cfg.protocol, lay, "bc_all", library=cfg.out).is_file():
                raise ArtifactError(f"no bc_all for {lay} (protocol {cfg.protocol}); run the bc stage first.")
            jobs.extend(ppo_jobs(cfg, lay))
        wave(jobs, cfg.together)
    return PipelineReport(results, time.perf_counter() - t0, notes)


def learning_curve_figure(protocol: str, layouts: list[str], out: Path, library: artifacts.Library = None) -> Path:
    """Mean soups per episode against env steps, one panel per layout, one line per PPO policy
    (the paper's Figure 5, bottom row), from the ``<name>.curve.csv`` files of the output library ``library``."""
    fig, axes = layout_panels(len(layouts), 3.2)
    for ax, lay in zip(axes[0], layouts, strict=True):
        folder = artifacts.artifact_dir(protocol, lay, library)
        files = sorted(folder.glob("*.curve.csv"), key=lambda p: (p.name != "baseline.curve.csv", p.name))
        for f in files:
            rows = read_curve(f)
            if rows:
                name = f.name.removesuffix(".curve.csv")
                line, = ax.plot([r["env_steps"] / 1e6 for r in rows], [r["soups_mean"] for r in rows],
                                label=name.replace("strategy_", "strategy "), lw=1.6 if name == "baseline" else 1.0)
                ev = [r for r in rows if "eval_p0" in r and "eval_p1" in r]
                if ev and name == "baseline":
                    ax.plot([r["env_steps"] / 1e6 for r in ev], [(r["eval_p0"] + r["eval_p1"]) / 40 for r in ev],
                            ls=":", marker=".", ms=3, color=line.get_color(), label="baseline with h_proxy")
        finish_panel(ax, lay, 40, "Carroll PPO_BC with H_proxy")
        if files:
            ax.legend(fontsize=5.5, loc="upper left", framealpha=0.6)
    axes[0][0].set_ylabel("soups per episode (training partner)", fontsize=8)
    return save_figure(fig, out)


__all__ = ["PipelineConfig", "PipelineError", "PipelineReport", "STAGES", "DEFAULT_STEPS", "DEFAULT_PPO", "library_ppo",
           "STRATEGY_REWARD", "validate", "run_pipeline", "bc_job", "population_job", "irl_job", "ppo_jobs",
           "learning_curve_figure"]
