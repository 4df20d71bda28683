"""PPO against a population of people: ``popgen``, the baseline fine-tuned with per-chef partners.

The PPO_BC baseline trained with one partner, ``bc_all``, the average train-split human. Here its
actor is the starting point, and PPO goes on with a partner drawn per game from a population of
per-chef BC models (:class:`mesh.agents.population_agent.PopulationAgent`: each of the ``n_envs``
games plays one chef, the chefs in equal shares): people differ, and a partner that has met many
of them should do better with a new one than one that met their average.

Settings (:data:`FINETUNE`): the task reward only (the shaping had ended in the baseline's own
training), a lower learning rate and the baseline's final entropy bonus, and the critic alone
learns for the first 300k steps (it starts untrained). For validation the partners are the chefs
outside a validation fold (:mod:`mesh.learn.validation_population`), for the shipped policy every
train-split chef (``train_split_chefs``); the test split is never used.
Shipped as ``src/mesh/pretrained/train/<layout>/popgen[-s<S>].pt`` with a manifest.

The equal-compute control ``baseline+1M`` (:data:`CONTROL`) is the same fine-tuning — the same
function, steps, seeds and hyperparameters — with the baseline's own single partner ``bc_all`` (a
population of one member) in place of the chefs: whatever ``popgen`` gains over it is the gain of
having met many people, not of the extra training (``--control``; shipped as
``baseline_plus_1m[-s<S>].pt``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

from mesh.agents.library import load_bc_policy
from mesh.agents.population_agent import PopulationAgent
from mesh.agents.ppo_agent import CONTROL, CONTROL_FILE  # the control's agent name and library file
from mesh.learn.multi_ppo import PolicyJob, batches, train_many
from mesh.learn.ppo import PPOConfig, train_ppo
from mesh.learn.shaping import RewardConfig
from mesh.learn.validation_population import train_split_chefs
from mesh.paths import cache_dir
from mesh.policies import artifacts
from mesh.policies.population import Population

NAME = "popgen"
CONTROL_STEPS = 1_000_000  # the control's name says its steps: it is trained with exactly these
FINETUNE = {"learning_rate": 3e-4, "lr_final": 1e-4, "ent_coef": 0.005, "ent_coef_final": 0.003,
            "actor_warmup_steps": 300_000, "init_actor": "bc",
            "reward": {"kind": "baseline", "shaping_horizon": 0.0}}


class _ActorAsBC:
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
    """The PPO job of :func:`train_popgen` (for training several together, :mod:`mesh.learn.multi_ppo`);
    ``overrides``: see :func:`finetune_config`; the baseline is read from the output library ``library`` first."""
    start = artifacts.load_model(artifacts.artifact_path("train", layout, artifacts.seeded_name("baseline", seed),
                                                         library=library))
    partner = PopulationAgent(partners, seed=seed + 1) if isinstance(partners, Population) else partners
    return PolicyJob(layout, partner, finetune_config(steps, seed, overrides), Path(workdir), _ActorAsBC(start))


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
    res = train_ppo(layout, job.partner, job.config, job.workdir, tensorboard=False, init_policy=job.init_policy)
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


def recipe_overrides(items: list[str], ap: argparse.ArgumentParser) -> dict:
    """``KEY=VALUE`` pairs as PPO fields (ints, floats or text); an unknown field is a usage error."""
    known = {f.name for f in fields(PPOConfig)}
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in known or key in ("total_steps", "seed", "reward"):
            ap.error(f"--response-config needs KEY=VALUE with a PPO field other than total_steps, seed and reward "
                     f"(got {item!r}).")
        try:
            out[key] = int(value)
        except ValueError:
            try:
                out[key] = float(value)
            except ValueError:
                out[key] = value
    return out


def recipe_tag(overrides: dict) -> str:
    """The work-folder suffix of a recipe with ``overrides`` ('' for the shipped recipe)."""
    return "".join(f"-{k}{v}" for k, v in overrides.items())


def main(argv: list[str] | None = None) -> int:
    """``python -m mesh.learn.population_ppo --layout L --seed S --steps N --out ROOT``: the shipped
    ``popgen`` (partners: every train-split chef); with ``--control`` the equal-compute control
    ``baseline+1M`` (partner ``bc_all``, 1M steps)."""
    ap = argparse.ArgumentParser(prog="python -m mesh.learn.population_ppo", description=main.__doc__)
    ap.add_argument("--layout", action="append", required=True)
    ap.add_argument("--seed", type=int, action="append", help="PPO training seeds (default 0)")
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--out", type=Path, required=True, help="library root (e.g. src/mesh/pretrained)")
    ap.add_argument("--control", action="store_true", help=f"train the equal-compute control {CONTROL} instead")
    ap.add_argument("--together", type=int, default=1,
                    help="(layout, seed) policies trained together in one process (mesh.learn.multi_ppo; 1: one at a time)")
    ap.add_argument("--response-config", action="append", default=[], metavar="KEY=VALUE",
                    help="replace a PPO field of the fine-tuning recipe, as python -m mesh.learn.ground_truth "
                         "--response-config does: the control for responses trained with the same recipe "
                         "(write it to a library of its own; the shipped control uses none)")
    a = ap.parse_args(argv)
    if a.control and a.steps != CONTROL_STEPS:
        ap.error(f"{CONTROL} is trained with {CONTROL_STEPS} steps, as popgen is.")
    if a.together < 1:
        ap.error("--together must be at least 1")
    overrides = recipe_overrides(a.response_config, ap)
    tag = recipe_tag(overrides)
    cmd = "python -m mesh.learn.population_ppo " + " ".join(sys.argv[1:] if argv is None else argv)
    name, file = (CONTROL, CONTROL_FILE) if a.control else (NAME, NAME)
    partner_kind = "bc_all" if a.control else "train-split chef population"
    runs = [(layout, seed) for layout in a.layout for seed in a.seed or [0]]
    partners = {layout: bc_all_partner(layout) if a.control else train_split_chefs(layout) for layout in a.layout}
    for batch in batches(runs, a.together):
        if a.together == 1:
            (layout, seed), = batch
            work = cache_dir() / "runs" / f"{file}-{layout}-s{seed}-{a.steps}{tag}"
            results = [train_popgen(layout, partners[layout], a.steps, seed, work, name=name, overrides=overrides)]
        else:
            jobs = [popgen_job(layout, partners[layout], a.steps, seed,
                               cache_dir() / "runs" / f"{file}-{layout}-s{seed}-{a.steps}{tag}-multi", overrides)
                    for layout, seed in batch]
            results = [(r.payload, popgen_metrics(r, job.partner)) for r, job in zip(train_many(jobs), jobs, strict=True)]
        for (layout, seed), (payload, metrics) in zip(batch, results, strict=True):
            print(f"wrote {save_popgen(layout, payload, metrics, seed, a.out, cmd, file, partner_kind)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
