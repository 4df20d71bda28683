"""What the reproduce experiment runs (:class:`Plan`), what each of its steps returns (:class:`Section`), and the
helpers the steps share (running a ``mesh`` sub-command, table cells)."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from mesh.errors import MeshError
from mesh.evaluate.results import markdown_table

PROTOCOLS = {
    # protocol: (proxy partner, default games per position with it, report title)
    "all": ("h_all", 25, "paper protocol: `all` library (every team), human-(ALL) proxy"),
    "train": ("h_proxy", 100, "held-out protocol: `train` library (train split), held-out people"),
}
CONTROL = "baseline+1M"  # the equal-compute control (mesh run popgen --control)
AGENTS = ("mesh", "mesh-bayes", "mesh-adapt", "baseline", CONTROL)
BELIEF_AGENTS = ("mesh", "mesh-bc", "mesh-bayes", "mesh-adapt")
COMPARED = ("mesh", "mesh-bayes", "mesh-adapt")  # each gets paired tables against the baseline and the control
TITLES = {"mesh": "MESH", "mesh-bayes": "MESH-Bayes", "mesh-adapt": "MESH-adapt"}
ACTION_RULES = ("sample", "argmax")


@dataclass
class Section:
    """One part of the report: its Markdown lines and the numbers behind them."""

    lines: list[str] = field(default_factory=list)
    data: dict = field(default_factory=dict)


@dataclass
class Plan:
    """Everything a reproduce run is asked to do."""

    layouts: list[str]
    protocol: str = "train"
    games: int | None = None  # games per position with the proxy partner
    population_games: int = 20  # games per population member per position and PPO training seed
    truth_games: int = 10  # games per ground-truth test partner per position and PPO training seed
    seeds: list[int] = field(default_factory=lambda: [0])
    train_seeds: tuple[int, ...] = (0, 1, 2)
    action_rule: str = "sample"  # the report's main rule; the other is summarised beside it
    skip_train: bool = False
    out: Path = Path("docs/results.md")
    figures: Path = Path("docs/figures/results")
    merge: bool = False  # write the protocol's section of the one report ``out`` (mesh.experiments.reproduce.document)
    readme: Path | None = None  # a README whose headline block is rewritten from the summaries

    @property
    def partner(self) -> str:
        return PROTOCOLS[self.protocol][0]

    @property
    def proxy_games(self) -> int:
        return self.games or PROTOCOLS[self.protocol][1]

    @property
    def other_rule(self) -> str:
        return next(r for r in ACTION_RULES if r != self.action_rule)


def _mesh(args: list[str], env: dict[str, str] | None = None) -> str:
    """Run a ``mesh`` sub-command in a child process; its stdout."""
    cmd = [sys.executable, "-m", "mesh", *args]
    print(f"$ mesh {shlex.join(args)}", file=sys.stderr, flush=True)
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, env={**os.environ, **(env or {})})
    if proc.returncode != 0:
        raise MeshError(f"`mesh {shlex.join(args)}` failed with exit status {proc.returncode}.")
    return proc.stdout


def cell(layout: str, idx: int) -> str:
    return f"{layout} (chef {int(idx) + 1})"


def _table(df: pd.DataFrame) -> str:
    return markdown_table(df)


def _rel(path: Path, report: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path(report).resolve().parent))
    except ValueError:
        return str(path)
