"""Carry the library's PPO manifests over to the current job-key scheme without retraining (a migration).

The PPO job key used to include the reporting settings ``eval_games`` / ``eval_every`` and no
assignment digest. For each PPO manifest of the library this recomputes the key the artefact was
made under (the old scheme, trying the evaluation settings the library was trained with) from the
current job of the same name; only when that old key equals the manifest's ``config_key`` (so the
artefact provably came from this job's config) is the key rewritten to the current scheme, with the
old one kept as ``legacy_config_key``. Anything else is left alone (and will be retrained).

    mesh run rekey-library [--protocol train --protocol all] [--dry-run]
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Literal

from mesh.env.layout import STUDY_LAYOUTS
from mesh.experiments import ConfigError
from mesh.learn.jobs import Job, keyed_config
from mesh.learn.pipeline import PipelineConfig, ppo_jobs
from mesh.paths import atomic_write_text
from mesh.policies import artifacts

_EVAL_TRIES = [(g, e) for g in (100, 50, 0) for e in (500_000, 1_000_000, 2_000_000, 0)]


def legacy_key(job: Job, eval_games: int, eval_every: int) -> str:
    """The key ``job`` had under the old scheme with those evaluation settings."""
    conf = {k: v for k, v in job.config.items() if k != "teams_digest"}
    conf.update(eval_games=eval_games, eval_every=eval_every)
    blob = json.dumps([job.kind, job.layout, job.protocol, job.name, keyed_config(conf)], sort_keys=True)
    return hashlib.sha1(blob.encode()).hexdigest()[:12]


def rekey(protocols: list[str], layouts: list[str], seeds: list[int], dry_run: bool = False) -> list[dict]:
    """Rewrite the keys that provably match; returns one row per PPO manifest looked at."""
    rows = []
    for protocol in protocols:
        for layout in layouts:
            cfg = PipelineConfig(layouts=[layout], protocol=protocol, ppo_seeds=seeds)
            for job in ppo_jobs(cfg, layout):
                path = artifacts.pretrained_root() / protocol / layout / f"{job.name}.json"
                if not path.is_file():
                    continue
                doc = artifacts.read_manifest(path)
                old = doc.get("config_key")
                status = "current" if old == job.key else "no match"
                if old != job.key:
                    for games, every in _EVAL_TRIES:
                        if legacy_key(job, games, every) == old:
                            status = f"rekeyed (was eval_games={games}, eval_every={every})"
                            if not dry_run:
                                doc["legacy_config_key"], doc["config_key"] = old, job.key
                                atomic_write_text(path, json.dumps(doc, indent=2) + "\n")
                            break
                rows.append({"artefact": f"{protocol}/{layout}/{job.name}", "status": status})
    return rows


@dataclass
class Config:
    """Which manifests to look at, and whether to rewrite them."""

    protocol: list[Literal["train", "all"]] = field(default_factory=list, metadata={"help": "train or all (default both; repeatable)."})
    ppo_seed: list[int] = field(default_factory=list, metadata={"help": "PPO training seeds (default 0 1 2)."})
    dry_run: bool = field(default=False, metadata={"help": "Report what would change; write nothing."})

    def __post_init__(self) -> None:
        bad = [p for p in self.protocol if p not in artifacts.PROTOCOLS]
        if bad:
            raise ConfigError(f"unknown protocol '{bad[0]}'; choose {' or '.join(artifacts.PROTOCOLS)}.")


def main(config: Config) -> int:
    """Rekey what provably matches; 1 when a manifest matched no known scheme (it will be retrained)."""
    a = config
    rows = rekey(a.protocol or list(artifacts.PROTOCOLS), list(STUDY_LAYOUTS), a.ppo_seed or [0, 1, 2], a.dry_run)
    for r in rows:
        print(f"{r['artefact']}: {r['status']}")
    return 0 if all(r["status"] != "no match" for r in rows) else 1

