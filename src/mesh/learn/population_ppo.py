"""PPO against a population of people: ``popgen``, the baseline fine-tuned with per-chef partners.

The PPO_BC baseline trained with one partner, ``bc_all``, the average train-split human. Here its
actor is the starting point, and PPO goes on with a partner drawn per game from a population of
per-chef BC models (:class:`mesh.agents.members.PopulationAgent`: each of the ``n_envs``
games plays one chef, the chefs in equal shares): people differ, and a partner that has met many
of them should do better with a new one than one that met their average.

Settings (:data:`FINETUNE`): the task reward only (the shaping had ended in the baseline's own
training), a lower learning rate and the baseline's final entropy bonus, and the critic alone
learns for the first 300k steps (it starts untrained). For validation the partners are the chefs
outside a validation fold (:mod:`mesh.learn.validation_population`), for the shipped policy every
train-split chef (``train_split_chefs``); the test split is never used.
Shipped as ``src/mesh/pretrained/train/<layout>/popgen[-s<S>].pt`` with a manifest.

The equal-compute control ``baseline+1M`` (:data:`mesh.agents.ppo_agent.CONTROL`) is the same fine-tuning — the same
function, steps, seeds and hyperparameters — with the baseline's own single partner ``bc_all`` (a
population of one member) in place of the chefs: whatever ``popgen`` gains over it is the gain of
having met many people, not of the extra training (``mesh run popgen --control``,
:mod:`mesh.experiments.popgen`; shipped as ``baseline_plus_1m[-s<S>].pt``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from mesh.agents.library import load_bc_policy
from mesh.agents.members import PopulationAgent
from mesh.learn.ppo import PolicyJob, PPOConfig, train_ppo
from mesh.learn.shaping import RewardConfig
from mesh.policies import artifacts
from mesh.policies.population import Population

NAME = "popgen"
CONTROL_STEPS = 1_000_000  # the control's name says its steps: it is trained with exactly these
FINETUNE = {"learning_rate": 3e-4, "lr_final": 1e-4, "ent_coef": 0.005, "ent_coef_final": 0.003,
            "actor_warmup_steps": 300_000, "init_actor": "bc",
            "reward": {"kind": "baseline", "shaping_horizon": 0.0}}


class ActorAsBC:
    """A PPO actor seen as a BC network (mean 0, std 1 / obs_scale), so that
    :func:`mesh.learn.ppo.init_actor_from_bc` copies it unchanged into a new PPO model."""

    def __init__(self, payload: dict):
        self.weights = [np.asarray(w, np.float64) for w in payload["weights"]]
        self.biases = [np.asarray(b, np.float64) for b in payload["biases"]]
        scale = np.asarray(payload["obs_scale"], np.float64)
        self.mean = np.zeros_like(scale)
        self.std = 1.0 / scale


def finetune_config(steps: int, seed: int, overrides: dict | None = None):
    """The fine-tuning recipe (:data:`FINETUNE`) for ``steps`` and ``seed``; ``overrides`` replace
    PPO fields (an experiment's recipe; every shipped policy uses none)."""
    conf = {k: v for k, v in FINETUNE.items() if k != "reward"} | dict(overrides or {})
    return PPOConfig(total_steps=int(steps), seed=int(seed), reward=RewardConfig(**FINETUNE["reward"]), **conf)


def popgen_job(layout: str, partners, steps: int, seed: int, workdir: Path, overrides: dict | None = None,
               library: Path | None = None) -> PolicyJob:
    """The PPO job of :func:`train_popgen` (for training several together, :func:`mesh.learn.ppo.train_many`);
    ``overrides``: see :func:`finetune_config`; the baseline is read from the output library ``library`` first."""
    start = artifacts.load_model(artifacts.artifact_path("train", layout, artifacts.seeded_name("baseline", seed),
                                                         library=library))
    partner = PopulationAgent(partners, seed=seed + 1) if isinstance(partners, Population) else partners
    return PolicyJob(layout, partner, finetune_config(steps, seed, overrides), Path(workdir), ActorAsBC(start))


def popgen_metrics(res, partner) -> dict:
    """A fine-tuning's metrics with the names of its partners."""
    metrics = dict(res.metrics)
    metrics["partners"] = partner.population.names
    return metrics


def train_popgen(layout: str, partners, steps: int, seed: int, workdir: Path, log=print,
                 name: str = NAME, overrides: dict | None = None, library: Path | None = None) -> tuple[dict, dict]:
    """Fine-tune the baseline of training seed ``seed`` with ``partners`` (a Population, or any
    partner agent with ``population.names``, e.g. a pool of ground-truth partners); returns
    (payload, metrics). The control calls it with the one-member population ``bc_all``."""
    job = popgen_job(layout, partners, steps, seed, workdir, overrides, library)
    t0 = time.perf_counter()
    res = train_ppo(layout, job.partner, job.config, job.workdir, init_policy=job.init_policy)
    metrics = popgen_metrics(res, job.partner)
    log(f"{layout}/{name} seed {seed}: {steps} steps with {len(metrics['partners'])} partners in "
        f"{time.perf_counter() - t0:.0f}s")
    return res.payload, metrics


def bc_all_partner(layout: str):
    """The baseline's own partner ``bc_all`` as a one-member population (the control's partner)."""
    return Population.stack(layout, [("bc_all", 0)], [load_bc_policy("bc_all", layout, "train")])


def save_popgen(layout: str, payload: dict, metrics: dict, seed: int, root: Path, command: str,
                file: str = NAME, partner: str = "train-split chef population") -> Path:
    """``<root>/train/<layout>/<file>[-sS].pt`` (``popgen`` or the control) and its manifest."""
    folder = Path(root) / "train" / layout
    name = artifacts.seeded_name(file, seed)
    pt = artifacts.save_model(folder / f"{name}.pt", payload)

    artifacts.write_manifest(folder / f"{name}.json", command, seed, metrics, json.loads(payload["config"]),
                             kind="ppo", layout=layout, protocol="train", name=name,
                             partner=partner, start="baseline")
    return pt
