"""What ``mesh reproduce`` does once it runs (its options: :mod:`mesh.cli.reproduce`)."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.agents.library import load
from mesh.agents.registry import check_action_rule
from mesh.cli.ledger import invocation
from mesh.cli.outputs import check_output
from mesh.cli.progress import progress
from mesh.env.layout import STUDY_LAYOUTS
from mesh.errors import MeshError
from mesh.evaluate import test_ledger
from mesh.evaluate.reproduce import held_out_use, run
from mesh.evaluate.reproduce_plan import Plan


def command(ctx: typer.Context, layout: list[str], all_layouts: bool, protocol: str, games: int | None,
            population_games: int, truth_games: int, seeds: int, train_seeds: int, action_rule: str,
            skip_train: bool, out: Path | None, figures: Path) -> None:
    """The work of ``mesh reproduce`` (its options: :mod:`mesh.cli.reproduce`)."""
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
