"""``mesh evaluate``: play a library agent with a partner on the batched engine and summarise."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call
from mesh.cli.options import choice


def command(
    ctx: typer.Context,
    agent: str = typer.Option(..., "--agent", help="Agent name (bc_all, h_proxy, h_all, bc:<k>, baseline, ...)."),
    partner: str = typer.Option(..., "--partner", help="Partner name (treated as the human for fluency): "
                                 "h_proxy, h_population, h_chef:<trial_id>:<player>, ..."),
    layout: str | None = typer.Option(None, "--layout", help="One layout."),
    all_layouts: bool = typer.Option(False, "--all", help="All five study layouts."),
    games: int = typer.Option(100, "--games", min=1, help="Games per layout and player order (with "
                              "--partner h_population: per population member)."),
    seed: int = typer.Option(0, "--seed"),
    protocol: str = typer.Option("train", "--protocol", callback=choice("train", "all"), help="train or all: which library to load."),
    agent_index: list[int] | None = typer.Option(None, "--agent-index", help="0 or 1 (default both)."),
    horizon: int = typer.Option(400, "--horizon", min=1),
    train_seed: list[int] | None = typer.Option(None, "--train-seed", help="PPO training seed of the library "
                                                "(repeatable: games of every seed pooled; default 0)."),
    action_rule: str = typer.Option("sample", "--action-rule", help="How the agent acts on its policy: sample "
                                    "(default, every learned agent) or argmax; partners always sample."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list, one object per (layout, agent_index)."),
    library: Path | None = typer.Option(None, "--library", exists=True, file_okay=False, help="Read agents from DIR/<protocol>/<layout>/ first "
                                        "(e.g. a `mesh train --out DIR` library), then from the shipped library."),
) -> None:
    """Soups, reward and fluency means of AGENT with PARTNER, both player orders, G games each."""
    call("mesh.cli.actions.evaluate:command", **locals())
