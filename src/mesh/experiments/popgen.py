"""Fine-tune the baseline with the train-split chefs (popgen) or bc_all (the control baseline+1M).

``mesh run popgen --layout L --seed S --steps N --out ROOT`` trains the shipped ``popgen``
(partners: every train-split chef, :func:`mesh.learn.population_ppo.train_popgen`); with
``--control`` the equal-compute control ``baseline+1M`` (partner ``bc_all``, exactly 1M steps:
the same function, steps, seeds and hyperparameters). ``--response-config KEY=VALUE`` replaces a
PPO field of the recipe as ``mesh run ground-truth --response-config`` does: the control of
responses trained with that recipe (write it to a library of its own; the shipped control uses none).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

from mesh.agents.ppo_agent import CONTROL, CONTROL_FILE  # the control's agent name and library file
from mesh.experiments import ConfigError, command_line
from mesh.learn.population_ppo import (
    CONTROL_STEPS,
    NAME,
    bc_all_partner,
    popgen_job,
    popgen_metrics,
    save_popgen,
    train_popgen,
)
from mesh.learn.ppo import PPOConfig, batches, train_many
from mesh.learn.validation_population import train_split_chefs
from mesh.paths import cache_dir


def recipe_overrides(items: list[str]) -> dict:
    """``KEY=VALUE`` pairs as PPO fields (ints, floats or text); an unknown field is a :class:`ConfigError`."""
    known = {f.name for f in fields(PPOConfig)}
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in known or key in ("total_steps", "seed", "reward"):
            raise ConfigError(f"--response-config needs KEY=VALUE with a PPO field other than total_steps, seed "
                              f"and reward (got {item!r}).")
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


@dataclass
class Config:
    """``mesh run popgen``'s options."""

    layout: list[str] = field(metadata={"help": "layouts to train (repeat the option for more)"})
    out: Path = field(metadata={"help": "library root (e.g. src/mesh/pretrained)"})
    seed: list[int] = field(default_factory=list, metadata={"help": "PPO training seeds (default 0)"})
    steps: int = field(default=1_000_000, metadata={"help": "PPO steps of each fine-tuning"})
    control: bool = field(default=False, metadata={"help": f"train the equal-compute control {CONTROL} instead"})
    together: int = field(default=1, metadata={"help": "(layout, seed) policies trained together in one process "
                                                       "(mesh.learn.ppo.train_many; 1: one at a time)"})
    response_config: list[str] = field(default_factory=list, metadata={
        "help": "KEY=VALUE: replace a PPO field of the fine-tuning recipe, as mesh run ground-truth "
                "--response-config does (write it to a library of its own; the shipped control uses none)"})

    def __post_init__(self) -> None:
        if self.control and self.steps != CONTROL_STEPS:
            raise ConfigError(f"{CONTROL} is trained with {CONTROL_STEPS} steps, as popgen is.")
        if self.together < 1:
            raise ConfigError("--together must be at least 1.")
        recipe_overrides(self.response_config)


def main(config: Config) -> int:
    """Train ``popgen`` (or, with ``control``, ``baseline+1M``) for every layout and seed into ``out``."""
    overrides = recipe_overrides(config.response_config)
    tag = recipe_tag(overrides)
    cmd = command_line("popgen", config)
    name, file = (CONTROL, CONTROL_FILE) if config.control else (NAME, NAME)
    partner_kind = "bc_all" if config.control else "train-split chef population"
    runs = [(layout, seed) for layout in config.layout for seed in config.seed or [0]]
    partners = {layout: bc_all_partner(layout) if config.control else train_split_chefs(layout)
                for layout in config.layout}
    for batch in batches(runs, config.together):
        if config.together == 1:
            (layout, seed), = batch
            work = cache_dir() / "runs" / f"{file}-{layout}-s{seed}-{config.steps}{tag}"
            results = [train_popgen(layout, partners[layout], config.steps, seed, work, name=name, overrides=overrides)]
        else:
            jobs = [popgen_job(layout, partners[layout], config.steps, seed,
                               cache_dir() / "runs" / f"{file}-{layout}-s{seed}-{config.steps}{tag}-multi", overrides)
                    for layout, seed in batch]
            results = [(r.payload, popgen_metrics(r, job.partner)) for r, job in zip(train_many(jobs), jobs, strict=True)]
        for (layout, seed), (payload, metrics) in zip(batch, results, strict=True):
            print(f"wrote {save_popgen(layout, payload, metrics, seed, config.out, cmd, file, partner_kind)}")
    return 0


__all__ = ["Config", "main", "recipe_overrides", "recipe_tag"]
