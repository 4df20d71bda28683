"""``mesh reproduce``: data → strategies → library → evaluation, and the results report.

The steps live in :mod:`mesh.evaluate.reproduce`; this module only reads the options.
"""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.agents.library import load
from mesh.agents.registry import check_action_rule
from mesh.cli.ledger import invocation
from mesh.cli.options import choice
from mesh.cli.outputs import check_output
from mesh.cli.progress import progress
from mesh.env.layout import STUDY_LAYOUTS
from mesh.errors import MeshError
from mesh.evaluate import test_ledger
from mesh.evaluate.reproduce import held_out_use, run
from mesh.evaluate.reproduce_plan import Plan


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
    check_action_rule(action_rule)
    layouts = list(STUDY_LAYOUTS) if all_layouts else list(layout or [])
    if not layouts:
        raise MeshError("name at least one --layout, or pass --all.")
    unknown = [x for x in layouts if x not in STUDY_LAYOUTS]
    if unknown:
        raise MeshError(f"unknown layout(s) {unknown}; the study layouts are {', '.join(STUDY_LAYOUTS)}.")
    out = out or Path("docs/results.md" if protocol == "train" else "docs/results-paper.md")
    check_output(out, "--out")
    check_output(figures, "--figures", kind="dir")
    plan = Plan(layouts=layouts, protocol=protocol, games=games, population_games=population_games,
                truth_games=truth_games,
                seeds=list(range(seeds)), train_seeds=tuple(range(train_seeds)), action_rule=action_rule,
                skip_train=skip_train, out=out, figures=figures)
    if skip_train:  # every policy the evaluation needs, before minutes of data checks and fits
        with progress("checking the library"):
            for lay in layouts:
                for ts in plan.train_seeds:
                    for name in ("baseline", "mesh"):
                        load(name, lay, protocol=protocol, train_seed=ts)
    with progress("reproducing: data, strategies, library, evaluation") as step:
        summary = run(plan, progress=step)
    agents, partners = held_out_use(plan, summary)
    test_ledger.record(invocation(ctx), agents, partners, layouts,
                       {"seeds": plan.seeds, "train_seeds": list(plan.train_seeds)},
                       [out, figures / f"summary_{protocol}.json"], protocol=protocol, action_rule=action_rule)
    typer.echo(f"wrote {out}")
