"""``mesh reproduce``: data → strategies → library → evaluation, and the results report.

The reproduce experiment (:mod:`mesh.experiments.reproduce`, also ``mesh run reproduce``) does the
work; this module reads its options (the fields of its ``Config``), checks the output paths and runs it
with the command line's progress bars.
"""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call, load
from mesh.cli.options import choice
from mesh.cli.outputs import check_output
from mesh.cli.progress import progress
from mesh.experiments import ConfigError


def command(
    layout: list[str] = typer.Option(None, "--layout", help="A study layout (repeatable)."),
    all_layouts: bool = typer.Option(False, "--all", help="All 5 study layouts."),
    protocol: str = typer.Option("train", callback=choice("train", "all"), help="train (held-out library and people) or all (the paper's)."),
    games: int | None = typer.Option(None, min=1, help="Games per position with the proxy partner "
                                     "(default 100 for train, 25 for all)."),
    population_games: int = typer.Option(20, "--population-games", min=1,
                                         help="Games per population member, position and PPO training seed."),
    truth_games: int = typer.Option(10, "--truth-games", min=1,
                                    help="Games per ground-truth test partner, position and PPO training seed."),
    seeds: int = typer.Option(1, min=1, help="Evaluation seeds per condition."),
    train_seeds: int = typer.Option(3, "--train-seeds", min=1, help="PPO training seeds 0..N-1 of the baseline "
                                    "and of MESH's experts."),
    action_rule: str = typer.Option("sample", "--action-rule", help="The report's main action rule for every "
                                    "learned agent (sample or argmax); the other is summarised beside it."),
    skip_train: bool = typer.Option(False, help="Use the library as it is (it must match the strategies)."),
    out: Path | None = typer.Option(None, help="The Markdown report (default docs/results.md for train, "
                                    "docs/results-paper.md for all)."),
    figures: Path = typer.Option(Path("docs/figures/results"), help="Folder for the report's figures and JSON."),
) -> None:
    """Run the whole MESH pipeline for some layouts and write the results report."""
    try:
        config = call("mesh.experiments.reproduce:Config", layout=list(layout or []), all=all_layouts,
                      protocol=protocol, games=games, population_games=population_games, truth_games=truth_games,
                      seeds=seeds, train_seeds=train_seeds, action_rule=action_rule, skip_train=skip_train,
                      out=out, figures=figures)
    except ConfigError as exc:
        raise typer.core._click.exceptions.UsageError(str(exc)) from None
    check_output(config.report, "--out")
    check_output(figures, "--figures", kind="dir")
    raise typer.Exit(load("mesh.experiments.reproduce:main")(config, progress=progress))
