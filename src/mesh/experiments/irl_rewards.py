"""Fit the MaxEnt IRL rewards θ_k of every strategy of a layout (irl_theta.json), outside the pipeline.

What ``mesh train --stage irl`` fits, by :func:`mesh.learn.irl.fit_strategy_rewards`, with another
seed, into another library root, or (``--standin``) with the onion-role stand-in assignment when a
layout has no fitted strategies. The manifest records this command.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from mesh.experiments import ConfigError, command_line
from mesh.learn.irl import IRLConfig, fit_strategy_rewards
from mesh.policies import artifacts


@dataclass
class Config:
    """Which layouts, with which seed, into which library."""

    layout: list[str] = field(metadata={"help": "A layout (repeatable)."})
    protocol: Literal["train", "all"] = field(default="train", metadata={"help": "train (train split) or all (every team)."})
    standin: bool = field(default=False,
                          metadata={"help": "Use the onion-role stand-in assignment if no strategies exist."})
    seed: int = field(default=0, metadata={"help": "Random seed."})
    out: Path | None = field(default=None, metadata={"help": "Library root (default: the package's)."})

    def __post_init__(self) -> None:
        if not self.layout:
            raise ConfigError("name at least one --layout.")
        if self.protocol not in artifacts.PROTOCOLS:
            raise ConfigError(f"unknown protocol '{self.protocol}'; choose {' or '.join(artifacts.PROTOCOLS)}.")


def main(config: Config) -> int:
    """Fit and save θ_k for every layout."""
    command = command_line("irl-rewards", config)
    for lay in config.layout:
        fit_strategy_rewards(lay, config.protocol, config=IRLConfig(seed=config.seed), out_root=config.out,
                             command=command, use_standin=config.standin)
    return 0


__all__ = ["Config", "main"]
