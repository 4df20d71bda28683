"""``mesh reproduce``: data → strategies → library → evaluation, and the results report.

The steps live in :mod:`mesh.evaluate.reproduce`; this module only reads the options.
"""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call
from mesh.cli.options import choice


def command(
    ctx: typer.Context,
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
    call("mesh.cli.actions.reproduce:command", **locals())
