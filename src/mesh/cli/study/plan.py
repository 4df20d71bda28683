"""``mesh study plan``: the counterbalancing plan of a study's participants."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call


def plan(
    participants: int = typer.Option(..., "--participants", min=1, max=100_000, help="Participants (slots 0..N-1)."),
    config: Path | None = typer.Option(None, "--config", help="study.toml (default: the shipped one)."),
    as_json: bool = typer.Option(False, "--json", help="Print every participant's rounds and the cell counts as JSON."),
) -> None:
    """The counterbalancing plan: every participant's rounds and how balanced each cell is."""
    call("mesh.cli.actions.study_plan:plan", **locals())
