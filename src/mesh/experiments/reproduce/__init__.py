"""Reproduce the results end to end: data → strategies → library → evaluation, and the results report.

``mesh reproduce`` and ``mesh run reproduce`` run this experiment with the same options. It writes
its protocol's section of the one report ``docs/results.md`` (``--protocol train`` the held-out
protocol, ``--protocol all`` the paper's; :mod:`mesh.experiments.reproduce.document`) and the README's
headline table, or with ``--out FILE`` the protocol's whole report there, the report's figures and its
summary JSON, and records the run in the test ledger (it plays the held-out population). The steps
live in :mod:`mesh.experiments.reproduce.report` and the modules it chains.

Fair comparison rules (docs/results.md): every learned agent of a table acts under the same action
rule; the held-out population table pairs agents by person (each member plays every agent with the
same seeds); agents are never scored against a model they use inside themselves without saying so.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal, get_args

from mesh.experiments import ConfigError, command_line
from mesh.layout_names import STUDY_LAYOUTS

if TYPE_CHECKING:
    from mesh.experiments.reproduce.plan import Plan

# This module holds only the options and the entry point: it imports the library inside main(), so
# that `mesh reproduce --help` and `mesh run reproduce --help` load neither the engine nor torch.
ActionRule = Literal["sample", "argmax"]


@dataclass
class Config:
    """The options of ``mesh reproduce`` (and ``mesh run reproduce``)."""

    layout: list[str] = field(default_factory=list, metadata={"help": "A study layout (repeatable)."})
    all: bool = field(default=False, metadata={"help": "All 5 study layouts."})
    protocol: Literal["train", "all"] = field(
        default="train", metadata={"help": "train (held-out library and people) or all (the paper's)."})
    games: int | None = field(default=None, metadata={
        "help": "Games per position with the proxy partner (default 100 for train, 25 for all)."})
    population_games: int = field(
        default=20, metadata={"help": "Games per population member, position and PPO training seed."})
    truth_games: int = field(
        default=10, metadata={"help": "Games per ground-truth test partner, position and PPO training seed."})
    seeds: int = field(default=1, metadata={"help": "Evaluation seeds per condition."})
    train_seeds: int = field(
        default=3, metadata={"help": "PPO training seeds 0..N-1 of the baseline and of MESH's experts."})
    action_rule: ActionRule = field(default="sample", metadata={
        "help": "The report's main action rule for every learned agent (sample or argmax); the other is "
                "summarised beside it."})
    skip_train: bool = field(default=False,
                             metadata={"help": "Use the library as it is (it must match the strategies)."})
    out: Path | None = field(default=None, metadata={"output": "file",
        "help": "Write the protocol's whole report to this file (default: its section of docs/results.md, "
                "and the README's headline table)."})
    figures: Path = field(default=Path("docs/figures/results"),
                          metadata={"output": "dir", "help": "Folder for the report's figures and JSON."})

    def __post_init__(self) -> None:
        if self.protocol not in ("train", "all"):
            raise ConfigError(f"unknown protocol '{self.protocol}'; choose train or all.")
        if self.action_rule not in get_args(ActionRule):
            raise ConfigError(f"unknown action rule '{self.action_rule}'; use sample or argmax.")
        for name in ("games", "population_games", "truth_games", "seeds", "train_seeds"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ConfigError(f"--{name.replace('_', '-')} must be at least 1, not {value}.")
        if not self.layouts:
            raise ConfigError("name at least one --layout, or pass --all.")
        unknown = [x for x in self.layouts if x not in STUDY_LAYOUTS]
        if unknown:
            raise ConfigError(f"unknown layout(s) {unknown}; the study layouts are {', '.join(STUDY_LAYOUTS)}.")

    @property
    def layouts(self) -> list[str]:
        """The layouts the run covers."""
        return list(STUDY_LAYOUTS) if self.all else list(self.layout or [])

    @property
    def report(self) -> Path:
        """The Markdown report this run writes."""
        return self.out or Path("docs/results.md")

    def plan(self) -> Plan:
        """What the run does, step by step."""
        from mesh.experiments.reproduce.plan import Plan  # noqa: PLC0415  heavy: the report's tables (pandas)

        return Plan(layouts=self.layouts, protocol=self.protocol, games=self.games,
                    population_games=self.population_games, truth_games=self.truth_games,
                    seeds=list(range(self.seeds)), train_seeds=tuple(range(self.train_seeds)),
                    action_rule=self.action_rule, skip_train=self.skip_train, out=self.report, figures=self.figures,
                    merge=self.out is None, readme=Path("README.md") if self.out is None else None)


@contextmanager
def _silent(_description: str, total: int | None = None) -> Iterator[Callable[..., None]]:
    yield lambda *_a, **_k: None


def main(config: Config,
         progress: Callable[..., AbstractContextManager[Callable[..., None]]] = _silent) -> int:
    """Run every step and write the report; ``progress(description)`` shows the waits (the command
    line passes its progress bars)."""
    from mesh.agents.library import load  # noqa: PLC0415  heavy: the engine and torch, only for a run
    from mesh.evaluate import test_ledger  # noqa: PLC0415  heavy: as above
    from mesh.experiments.reproduce.report import held_out_use, run  # noqa: PLC0415  heavy: as above

    plan = config.plan()
    if config.skip_train:  # every policy the evaluation needs, before minutes of data checks and fits
        with progress("checking the library"):
            for lay in plan.layouts:
                for ts in plan.train_seeds:
                    for name in ("baseline", "mesh"):
                        load(name, lay, protocol=plan.protocol, train_seed=ts)
    with progress("reproducing: data, strategies, library, evaluation") as step:
        summary = run(plan, progress=step)
    agents, partners = held_out_use(plan, summary)
    test_ledger.record(command_line("reproduce", config), agents, partners, plan.layouts,
                       {"seeds": plan.seeds, "train_seeds": list(plan.train_seeds)},
                       [plan.out, plan.figures / f"summary_{plan.protocol}.json"], protocol=plan.protocol,
                       action_rule=plan.action_rule, project=True)
    print(f"wrote {plan.out}")
    return 0


__all__ = ["Config", "main"]
