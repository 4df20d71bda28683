"""The training pipeline of the policy library (paper Algorithm 1): BC -> IRL -> PPO, per layout.

Three waves of independent jobs, each run by an executor (:mod:`mesh.learn.executors`):

1. ``bc``: ``bc_all``, ``h_proxy`` and ``bc_<k>`` of a layout (:func:`mesh.learn.bc_library.train_bc_models`),
   then (protocol train) the held-out population (:func:`mesh.learn.population.train_population`);
2. ``irl``: θ_k of every strategy k (:func:`mesh.learn.irl.fit_strategy_rewards`);
3. ``ppo``: ``baseline`` (partner ``bc_all``, Carroll's reward) and ``strategy_<k>`` (partner
   ``bc_<k>``, reward 20 per soup + θ̂_kᵀφ with θ_k rescaled to largest weight 5 + the annealed
   shaping: :data:`STRATEGY_REWARD`), each evaluated with ``h_proxy`` in both positions.

Every job is keyed by a hash of what its result depends on: its config, its partner's version and
the digest of the strategy assignments it is trained from (:func:`teams_digest`), but not the
reporting settings (``eval_games``, ``eval_every``: :data:`REPORTING_KEYS`). A job whose artefacts
carry that key, in the output library or the shipped one, is skipped; BC and IRL artefacts are also
checked against the teams they record having been trained on, so refitting one layout's strategies
retrains exactly that layout's affected jobs. A PPO job checkpoints into
``$MESH_CACHE/train/<protocol>/<layout>/<name>-<hash>/`` and a rerun of a killed job resumes there.
:func:`validate` checks every setting before anything trains.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mesh.errors import ArtifactError, MeshError
from mesh.paths import atomic_write_text, cache_dir
from mesh.policies import artifacts

STAGES = ("bc", "irl", "ppo")
# Carroll et al. 2019 PPO_BC + H_proxy (20 per soup, 400 steps), agent in position 0 / 1.
CARROLL_PPO_BC = {"cramped_room": (156.4, 163.9), "asymmetric_advantages": (72.6, 178.8),
                  "coordination_ring": (126.4, 129.8), "forced_coordination": (58.9, 76.9),
                  "counter_circuit": (69.5, 57.6)}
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
_ENV_KEYS = ("MESH_CACHE", "MESH_PRETRAINED", "MESH_LIBRARY_OUT", "MESH_STRATEGY_RESULTS", "MESH_DATA")
# Job settings that change what is reported about an artefact, not the artefact: left out of keys.
REPORTING_KEYS = ("eval_games", "eval_every")
# PPO settings left out of keys: which loop runs PPO (``sb3``, ``fast``, ``overlap``: the same algorithm and
# hyperparameters, shown to learn the same per env step in docs/benchmarks.md); the manifest records it.
UNKEYED_PPO = ("loop",)


class PipelineError(MeshError):
    """A training plan cannot run (bad layout, protocol, stage or setting)."""


@dataclass
class PipelineConfig:
    """What ``mesh train`` runs; PPO settings not given here are :class:`mesh.learn.ppo.PPOConfig`'s."""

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
    ppo: dict[str, Any] = field(default_factory=dict)  # overrides of PPOConfig fields
    bc: dict[str, Any] = field(default_factory=dict)  # overrides of BCConfig fields
    irl: dict[str, Any] = field(default_factory=dict)  # overrides of IRLConfig fields
    command: str = ""


@dataclass
class Job:
    """One unit of work; picklable so that any executor can run it."""

    kind: str  # bc | irl | ppo
    layout: str
    protocol: str
    name: str  # bc, irl_theta, baseline, strategy_<k>
    config: dict[str, Any]
    command: str
    env: dict[str, str] = field(default_factory=dict)

    @property
    def key(self) -> str:
        keyed = {k: v for k, v in _keyed(self.config).items() if k not in REPORTING_KEYS}
        if isinstance(keyed.get("ppo"), dict):
            keyed["ppo"] = {k: v for k, v in keyed["ppo"].items() if k not in UNKEYED_PPO}
        blob = json.dumps([self.kind, self.layout, self.protocol, self.name, keyed], sort_keys=True)
        return hashlib.sha1(blob.encode()).hexdigest()[:12]

    @property
    def label(self) -> str:
        return f"{self.layout}/{self.protocol}/{self.name}"

    @property
    def workdir(self) -> Path:
        loop = (self.config.get("ppo") or {}).get("loop", "sb3")
        suffix = "" if loop == "sb3" else f"-{loop}"  # each loop checkpoints in its own folder
        return cache_dir() / "train" / self.protocol / self.layout / f"{self.name}-{self.key}{suffix}"


# Reward settings added after the first library was trained: at these values they are left out of
# a job's key, so that artefacts trained before them keep their keys (and are not retrained).
_LATER_REWARD_DEFAULTS = {"task_reward": False, "theta_scale": 20.0, "utility": [], "pots": []}
_LATER_PPO_DEFAULTS = {"init_actor": "", "actor_warmup_steps": 0}
# The strategy policies' reward: the task's soup value (20 per soup) plus θ_kᵀφ with θ_k rescaled so
# that its largest absolute weight is 5 (Carroll's shaping size), plus the annealed shaping.
STRATEGY_REWARD = {"task_reward": True, "theta_scale": 5.0}


def _keyed(config: dict[str, Any]) -> dict[str, Any]:
    ppo = config.get("ppo")
    if not isinstance(ppo, dict):
        return config
    ppo = {k: v for k, v in ppo.items() if not (k in _LATER_PPO_DEFAULTS and v == _LATER_PPO_DEFAULTS[k])}
    reward = ppo.get("reward")
    if isinstance(reward, dict):
        ppo["reward"] = {k: v for k, v in reward.items()
                         if not (k in _LATER_REWARD_DEFAULTS and v == _LATER_REWARD_DEFAULTS[k])}
    return {**config, "ppo": ppo}


# ---- configs and validation ---------------------------------------------------------------------

def _normalise(d: Any) -> Any:
    return json.loads(json.dumps(d))


def bc_config(cfg: PipelineConfig):
    from mesh.learn.bc import BCConfig

    return _build(BCConfig, {"seed": cfg.seed, **cfg.bc}, "BC")


def irl_config(cfg: PipelineConfig):
    from mesh.learn.irl import IRLConfig

    return _build(IRLConfig, {"seed": cfg.seed, **cfg.irl}, "IRL")


def ppo_config(cfg: PipelineConfig, layout: str, reward: dict[str, Any] | None = None, seed: int | None = None):
    from mesh.learn.ppo import PPOConfig
    from mesh.learn.shaping import RewardConfig

    over = {**DEFAULT_PPO, **cfg.ppo}
    rew = {**asdict(RewardConfig()), **over.pop("reward", {}), **(reward or {})}
    strategy = rew.get("kind") == "strategy"
    steps = ((cfg.strategy_steps if strategy else None) or cfg.steps or over.pop("total_steps", None)
             or DEFAULT_STEPS.get(layout, 4_000_000))
    over.pop("total_steps", None)
    conf = {"total_steps": int(steps), "seed": cfg.seed, **over, "reward": RewardConfig(**rew)}
    if seed is not None:
        conf["seed"] = int(seed)
    return _build(PPOConfig, conf, "PPO")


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
    from mesh.env.layout import imported_layout_names, layout_names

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
    if "bc" in cfg.stages:
        bc_config(cfg)
    if "irl" in cfg.stages and cfg.strategies:
        irl_config(cfg)
    if "ppo" in cfg.stages:
        for lay in cfg.layouts:
            ppo_config(cfg, lay).validate()
            if cfg.strategies:
                ppo_config(cfg, lay, {"kind": "strategy", "theta": [1.0] * 6}).validate()


def teams_of(assign: dict[str, int] | None, k: int) -> list[str]:
    """The teams of strategy ``k`` in an assignment map, sorted."""
    return sorted(t for t, s in (assign or {}).items() if int(s) == int(k))


def teams_digest(assign: dict[str, int] | None, k: int | None = None) -> str:
    """A digest of the assignments an artefact depends on: strategy ``k``'s teams, or (``k`` None)
    the whole team → strategy map."""
    if k is None:
        blob = json.dumps(sorted((str(t), int(s)) for t, s in (assign or {}).items()))
    else:
        blob = json.dumps(teams_of(assign, k))
    return hashlib.sha1(blob.encode()).hexdigest()[:12]


def assignments(layout: str, protocol: str) -> dict[str, int] | None:
    """Team -> strategy of a layout from :mod:`mesh.strategy`, or None when there is none."""
    try:
        from mesh.strategy import load_assignments
    except ImportError:
        return None
    try:
        return load_assignments(layout, protocol)
    except (MeshError, OSError, KeyError, ValueError):
        return None


# ---- planning -----------------------------------------------------------------------------------

def _env() -> dict[str, str]:
    return {k: os.environ[k] for k in _ENV_KEYS if k in os.environ}


def bc_job(cfg: PipelineConfig, layout: str) -> Job:
    assign = assignments(layout, cfg.protocol) if cfg.strategies else None
    conf = {"bc": _normalise(asdict(bc_config(cfg))), "assignments": assign}
    return Job("bc", layout, cfg.protocol, "bc", conf, cfg.command, _env())


def population_job(cfg: PipelineConfig, layout: str) -> Job | None:
    """The held-out population of a layout (protocol train only; planned once ``bc_all`` exists):
    keyed by the BC config, ``bc_all``'s fingerprint and the test-split trial ids."""
    if cfg.protocol != "train":
        return None
    from mesh.learn.population import population_config

    conf = {"population": population_config(layout, bc_config(cfg))}
    return Job("population", layout, cfg.protocol, "population", conf, cfg.command, _env())


def irl_job(cfg: PipelineConfig, layout: str) -> Job | None:
    assign = assignments(layout, cfg.protocol)
    if not assign:
        return None
    conf = {"irl": _normalise(asdict(irl_config(cfg))), "assignments": assign,
            "partner": artifacts.fingerprint(layout, cfg.protocol, "bc_all")}
    return Job("irl", layout, cfg.protocol, "irl_theta", conf, cfg.command, _env())


def ppo_jobs(cfg: PipelineConfig, layout: str) -> list[Job]:
    """The PPO jobs of a layout, made after BC and IRL have run (their outputs are in the configs):
    the baseline and every strategy policy, once per PPO seed."""
    thetas: dict[str, list[float]] = {}
    assign = assignments(layout, cfg.protocol) if cfg.strategies else None
    if assign:
        path = artifacts.artifact_path(cfg.protocol, layout, "irl_theta", ".json")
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
            "partner_id": artifacts.fingerprint(layout, cfg.protocol, partner), "eval_games": cfg.eval_games,
            "eval_every": cfg.eval_every}
    if digest is not None:  # strategy policies: the teams their partner and reward come from
        conf["teams_digest"] = digest
    return Job("ppo", layout, cfg.protocol, name, conf, cfg.command, _env())


# ---- caching ------------------------------------------------------------------------------------

def _stamp_path(job: Job) -> Path:
    return cache_dir() / "train" / job.protocol / job.layout / f"{job.name}.done.json"


def is_done(job: Job) -> bool:
    """Whether ``job``'s artefacts exist and were made from exactly its config."""
    stamp = _stamp_path(job)
    if not stamp.is_file():
        return _library_done(job)
    try:
        doc = json.loads(stamp.read_text())
    except ValueError:
        return _library_done(job)
    if doc.get("key") != job.key:  # the stamp is another config's: the library may still hold this one
        return _library_done(job)
    return all(Path(p).is_file() for p in doc.get("outputs", []))


def _expected_names(job: Job) -> list[str]:
    if job.kind == "bc":
        return ["bc_all", "h_proxy"] + [f"bc_{k}" for k in sorted(set((job.config["assignments"] or {}).values()))]
    return [job.name]


def _name_done(job: Job, name: str) -> bool:
    """Whether the library holds ``name`` made from ``job``'s config (e.g. committed files)."""
    man = artifacts.artifact_path(job.protocol, job.layout, name, ".json")
    if not man.is_file() or (job.kind != "irl" and not man.with_suffix(".pt").is_file()):
        return False
    try:
        doc = artifacts.read_manifest(man)
    except ArtifactError:
        return False
    if job.kind == "ppo":
        return doc.get("config_key") == job.key
    if _normalise(doc.get("config")) != job.config[job.kind]:
        return False
    return _trained_on_current_teams(job, name, doc)


def _trained_on_current_teams(job: Job, name: str, doc: dict) -> bool:
    """Whether a BC or IRL manifest records exactly the teams the job's assignments give it.

    ``bc_<k>`` records its training teams (``metrics.train_teams``), ``irl_theta`` each strategy's
    (``metrics.per_strategy[k].teams``); ``bc_all`` and ``h_proxy`` do not depend on the strategies.
    """
    assign = job.config.get("assignments") or {}
    metrics = doc.get("metrics") if isinstance(doc.get("metrics"), dict) else {}
    if job.kind == "bc":
        k = name.removeprefix("bc_")
        if not k.isdigit():
            return True
        return sorted(metrics.get("train_teams") or []) == teams_of(assign, int(k))
    per = metrics.get("per_strategy") or {}
    wanted = {str(k): teams_of(assign, k) for k in sorted(set(assign.values()))}
    return {str(k): sorted(v.get("teams") or []) for k, v in per.items()} == wanted


def _library_done(job: Job) -> bool:
    """No stamp in this cache, but the library already holds this config's outputs."""
    return all(_name_done(job, name) for name in _expected_names(job))


def _mark_done(job: Job, outputs: list[Path], metrics: dict) -> None:
    doc = {"key": job.key, "job": job.label, "outputs": [str(p) for p in outputs], "metrics": metrics,
           "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    atomic_write_text(_stamp_path(job), json.dumps(doc, indent=2) + "\n")


# ---- running one job ------------------------------------------------------------------------------

def run_job(job: Job) -> dict[str, Any]:
    """Run one job (in any process); returns {"job", "skipped", "metrics", "seconds"}."""
    os.environ.update(job.env)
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
    from mesh.learn.bc import BCConfig
    from mesh.learn.bc_library import train_bc_models

    conf = dict(job.config["bc"])
    conf["hidden"] = tuple(conf["hidden"])
    missing = tuple(n for n in _expected_names(job) if not _name_done(job, n))
    res = train_bc_models(job.layout, job.protocol, BCConfig(**conf), assignments=job.config["assignments"] or {},
                          command=job.command, names=missing, log=lambda *a: None)
    outs = [artifacts.artifact_path(job.protocol, job.layout, n) for n in _expected_names(job)]
    return outs, {n: {"bc_bc_soups": m.get("bc_bc_soups", {}).get("soups_mean")} for n, m in res.items()}


def _run_population(job: Job) -> tuple[list[Path], dict]:
    from mesh.learn.bc import BCConfig
    from mesh.learn.population import population_config, train_population
    from mesh.policies.population import NAME

    conf = dict(job.config["population"]["bc"])
    conf["hidden"] = tuple(conf["hidden"])
    cfg = BCConfig(**conf)
    if population_config(job.layout, cfg) != job.config["population"]:
        raise ArtifactError(f"{job.label}: bc_all or the test split changed after planning; rerun `mesh train`.")
    metrics = train_population(job.layout, cfg, command=job.command, log=lambda *a: None)
    return ([artifacts.artifact_path(job.protocol, job.layout, NAME, s) for s in (".pt", ".json")],
            metrics["summary"])


def _run_irl(job: Job) -> tuple[list[Path], dict]:
    from mesh.learn.irl import IRLConfig, fit_strategy_rewards

    res = fit_strategy_rewards(job.layout, job.protocol, assignments=job.config["assignments"],
                               config=IRLConfig(**job.config["irl"]), command=job.command, log=lambda *a: None)
    return ([artifacts.artifact_path(job.protocol, job.layout, "irl_theta", ".json")],
            {"theta_unit": res["theta_unit"]})


def _progress_writer(job: Job, total: int):
    path = job.workdir / "progress.json"

    def write(row: dict) -> None:
        atomic_write_text(path, json.dumps({"env_steps": row["env_steps"], "total": total,
                                            "soups_mean": row["soups_mean"]}))
    return write


def _run_ppo(job: Job) -> tuple[list[Path], dict]:
    import shutil

    from mesh.agents.library import load
    from mesh.learn.ppo import PPOConfig, train_ppo

    config = PPOConfig.from_dict(job.config["ppo"])
    partner = load(job.config["partner"].replace("bc_", "bc:") if job.config["partner"] != "bc_all" else "bc_all",
                   job.layout, protocol=job.protocol, seed=config.seed + 1)
    games = job.config["eval_games"] or 50
    every = job.config.get("eval_every", 0)

    def check(payload: dict) -> tuple[float, float]:
        ev = evaluate_policy(payload, job.layout, job.protocol, games, config.seed + 17)
        return ev["reward_mean_p0"], ev["reward_mean_p1"]

    res = train_ppo(job.layout, partner, config, job.workdir, progress=_progress_writer(job, config.total_steps),
                    evaluate=check if every else None, eval_every=max(every, 1))
    metrics = dict(res.metrics)
    metrics["time_to_carroll_s"] = time_to_target(res.curve, job.layout)
    if job.config["eval_games"] > 0:
        metrics["h_proxy"] = evaluate_policy(res.payload, job.layout, job.protocol, job.config["eval_games"],
                                             config.seed)
    folder = artifacts.artifact_dir(job.protocol, job.layout)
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


def evaluate_policy(payload: dict, layout: str, protocol: str, games: int, seed: int) -> dict[str, Any]:
    """``reward_mean`` (20 per soup, 400 steps) of a PPO payload with ``h_proxy`` in both positions."""
    from mesh.agents.library import load
    from mesh.agents.ppo_agent import PPOAgent
    from mesh.policies.ppo import PPOPolicy
    from mesh.rollouts.play import play

    pol = PPOPolicy.from_payload(payload)
    out: dict[str, Any] = {"games": games}
    target = CARROLL_PPO_BC.get(layout)
    for idx in (0, 1):
        roll = play(PPOAgent(pol, seed=seed), load("h_proxy", layout, protocol=protocol, seed=seed + 1), layout,
                    games, seed=seed + 7919 * idx, agent_index=idx)
        out[f"reward_mean_p{idx}"] = float(roll.total_reward.mean())
        if target:
            out[f"carroll_p{idx}"] = target[idx]
    if target:
        out["beats_carroll"] = bool(out["reward_mean_p0"] >= target[0] and out["reward_mean_p1"] >= target[1])
    return out


# ---- the whole pipeline ------------------------------------------------------------------------------

@dataclass
class PipelineReport:
    results: list[dict[str, Any]]
    seconds: float
    notes: list[str]

    def to_dict(self) -> dict[str, Any]:
        return {"results": self.results, "seconds": round(self.seconds, 1), "notes": self.notes}


def run_pipeline(cfg: PipelineConfig, executor, progress=None) -> PipelineReport:
    """Validate, then run the BC, IRL and PPO waves; ``progress`` is a :class:`Progress`-like sink."""
    validate(cfg)
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    notes: list[str] = []

    def wave(jobs: list[Job]) -> None:
        if not jobs:
            return
        if progress is not None:
            progress.start(jobs, is_done)
        out = executor.run(run_job, jobs, poll=progress.poll if progress is not None else None)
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
            if not artifacts.artifact_path(cfg.protocol, lay, "bc_all").is_file():
                raise ArtifactError(f"no bc_all for {lay} (protocol {cfg.protocol}); run the bc stage first.")
            jobs.extend(ppo_jobs(cfg, lay))
        wave(jobs)
    return PipelineReport(results, time.perf_counter() - t0, notes)


def learning_curve_figure(protocol: str, layouts: list[str], out: Path) -> Path:
    """Mean soups per episode against env steps, one panel per layout, one line per PPO policy
    (the paper's Figure 5, bottom row), from the library's ``<name>.curve.csv`` files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mesh.learn.ppo import read_curve

    fig, axes = plt.subplots(1, len(layouts), figsize=(3.2 * len(layouts), 3.4), squeeze=False, sharey=False)
    for ax, lay in zip(axes[0], layouts, strict=True):
        folder = artifacts.artifact_dir(protocol, lay)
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
        target = CARROLL_PPO_BC.get(lay)
        if target:
            ax.axhline(sum(target) / 40, color="grey", ls="--", lw=0.8, label="Carroll PPO_BC with H_proxy")
        ax.set_title(lay.replace("_", " "), fontsize=9)
        ax.set_xlabel("env steps (M)", fontsize=8)
        ax.tick_params(labelsize=7)
        if files:
            ax.legend(fontsize=5.5, loc="upper left", framealpha=0.6)
    axes[0][0].set_ylabel("soups per episode (training partner)", fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


__all__ = ["PipelineConfig", "Job", "PipelineError", "PipelineReport", "STAGES", "CARROLL_PPO_BC",
           "DEFAULT_STEPS", "DEFAULT_PPO", "REPORTING_KEYS", "validate", "teams_digest", "run_pipeline", "run_job",
           "is_done", "evaluate_policy", "bc_job", "population_job", "irl_job", "ppo_jobs", "learning_curve_figure",
           "time_to_target"]
