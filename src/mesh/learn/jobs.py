"""Training jobs: what a job is, its key, and whether its artefacts are done.

A :class:`Job` is keyed by a hash of what its result depends on: its config, its partner's version
and the digest of the strategy assignments it is trained from (:func:`teams_digest`), but not the
reporting settings (:data:`REPORTING_KEYS`). A job is done when its stamp in the cache
(``$MESH_CACHE/train/<protocol>/<layout>/<name>.done.json``) carries its key, or when the output
library or the shipped one holds artefacts made from exactly its config (:func:`is_done`).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mesh.errors import ArtifactError
from mesh.paths import atomic_write_text, cache_dir
from mesh.policies import artifacts

# Job settings that change what is reported about an artefact, not the artefact: left out of keys.
REPORTING_KEYS = ("eval_games", "eval_every")


# PPO settings left out of keys: ``loop``, which of four implementations of the one algorithm trained a
# policy before there was one loop (mesh.learn.ppo), so that a config that still carries it keys as one
# without; ``critic_thread``, which changes where the update's critic half is computed, not its numbers.
UNKEYED_PPO = ("loop", "critic_thread")


@dataclass
class Job:
    """One unit of work; picklable so that any executor can run it."""

    kind: str  # bc | irl | ppo
    layout: str
    protocol: str
    name: str  # bc, irl_theta, baseline, strategy_<k>
    config: dict[str, Any]
    command: str
    env: dict[str, str] = field(default_factory=dict)  # user-facing overrides; executors pass them on
    out: str | None = None  # the library new artefacts go to (PipelineConfig.out); not part of the key

    @property
    def key(self) -> str:
        keyed = {k: v for k, v in keyed_config(self.config).items() if k not in REPORTING_KEYS}
        if isinstance(keyed.get("ppo"), dict):
            keyed["ppo"] = {k: v for k, v in keyed["ppo"].items() if k not in UNKEYED_PPO}
        blob = json.dumps([self.kind, self.layout, self.protocol, self.name, keyed], sort_keys=True)
        return hashlib.sha1(blob.encode()).hexdigest()[:12]

    @property
    def label(self) -> str:
        return f"{self.layout}/{self.protocol}/{self.name}"

    @property
    def workdir(self) -> Path:
        return cache_dir() / "train" / self.protocol / self.layout / f"{self.name}-{self.key}"


# Reward settings added after the first library was trained: at these values they are left out of
# a job's key, so that artefacts trained before them keep their keys (and are not retrained).
_LATER_REWARD_DEFAULTS = {"task_reward": False, "theta_scale": 20.0, "utility": [], "pots": []}
_LATER_PPO_DEFAULTS = {"init_actor": "", "actor_warmup_steps": 0}


def keyed_config(config: dict[str, Any]) -> dict[str, Any]:
    ppo = config.get("ppo")
    if not isinstance(ppo, dict):
        return config
    ppo = {k: v for k, v in ppo.items() if not (k in _LATER_PPO_DEFAULTS and v == _LATER_PPO_DEFAULTS[k])}
    reward = ppo.get("reward")
    if isinstance(reward, dict):
        ppo["reward"] = {k: v for k, v in reward.items()
                         if not (k in _LATER_REWARD_DEFAULTS and v == _LATER_REWARD_DEFAULTS[k])}
    return {**config, "ppo": ppo}


def _normalise(d: Any) -> Any:
    return json.loads(json.dumps(d))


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
    man = artifacts.artifact_path(job.protocol, job.layout, name, ".json", job.out)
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
