"""Train a layout's BC models (bc_all, h_proxy, bc_<k>) into a library, with other BC settings if asked.

The models ``mesh train --stage bc`` trains, by :func:`mesh.learn.bc_library.train_bc_models`,
outside the pipeline: with another STAY rule (the ``--stay-policy keep`` ablation of
docs/policies.md), only some of them (``--name``), or into another library root (``--out``). Each
manifest records this command.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from mesh.experiments import ConfigError, command_line
from mesh.learn.bc import STAY_POLICIES, BCConfig
from mesh.learn.bc_library import train_bc_models
from mesh.policies import artifacts


@dataclass
class Config:
    """Which layouts and models, with which BC settings, into which library."""

    layout: list[str] = field(metadata={"help": "A layout (repeatable)."})
    protocol: Literal["train", "all"] = field(default="train", metadata={"help": "train (train split) or all (every team)."})
    stay_policy: str = field(default=BCConfig.stay_policy,
                             metadata={"help": "keep or drop the STAY steps of the training data."})
    seed: int = field(default=0, metadata={"help": "Random seed."})
    games: int = field(default=BCConfig.eval_games, metadata={"help": "BC+BC games reported per model."})
    name: list[str] = field(default_factory=list,
                            metadata={"help": "Only these models: bc_all, h_proxy, bc_<k> (repeatable)."})
    out: Path | None = field(default=None, metadata={"help": "Library root (default: the package's)."})

    def __post_init__(self) -> None:
        if not self.layout:
            raise ConfigError("name at least one --layout.")
        if self.protocol not in artifacts.PROTOCOLS:
            raise ConfigError(f"unknown protocol '{self.protocol}'; choose {' or '.join(artifacts.PROTOCOLS)}.")
        if self.stay_policy not in STAY_POLICIES:
            raise ConfigError(f"unknown stay policy '{self.stay_policy}'; choose {' or '.join(STAY_POLICIES)}.")


def main(config: Config) -> int:
    """Train and save the models of every layout."""
    cfg = BCConfig(stay_policy=config.stay_policy, seed=config.seed, eval_games=config.games)
    command = command_line("bc-models", config)
    for lay in config.layout:
        train_bc_models(lay, config.protocol, cfg, out_root=config.out, names=tuple(config.name) or None,
                        command=command)
    return 0


__all__ = ["Config", "main"]
