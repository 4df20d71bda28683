"""``mesh study plan``: the counterbalancing plan of a study's participants."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mesh.cli.options import check_study_config
from mesh.cli.progress import loading, progress, quiet_for


def plan(
    participants: int = typer.Option(..., "--participants", min=1, max=100_000, help="Participants (slots 0..N-1)."),
    config: Path | None = typer.Option(None, "--config", exists=True, dir_okay=False, help="study.toml (default: the shipped one)."),
    as_json: bool = typer.Option(False, "--json", help="Print every participant's rounds and the cell counts as JSON."),
) -> None:
    """The counterbalancing plan: every participant's rounds and how balanced each cell is."""
    check_study_config(config)
    with loading("mesh study plan", quiet=quiet_for(as_json)):
        from mesh.study.config import load_config  # noqa: PLC0415  heavy: the study floor
        from mesh.study.design import plan_report  # noqa: PLC0415  heavy: numpy, the study floor
    with progress("planning the rounds", quiet=quiet_for(as_json)):
        rep = plan_report(load_config(config), participants)
    if as_json:
        typer.echo(json.dumps(rep))
        return
    typer.echo(f"{participants} participants, blocks of {rep['block_size']} ({rep['complete_blocks']} complete):")
    for fam, ok in rep["balanced"].items():
        vals = rep["counts"][fam].values()
        typer.echo(f"  {fam}: {'balanced' if ok else 'unbalanced'} ({len(rep['counts'][fam])} cells, "
                   f"counts {min(vals)}..{max(vals)})")
    near = rep["nearest_balanced"]
    if not all(rep["balanced"].values()):
        sizes = [str(n) for n in (near["below"], near["above"]) if n is not None]
        typer.echo(f"{participants} participants cannot be balanced with these crossings; the nearest balanced "
                   f"{'sizes are' if len(sizes) > 1 else 'size is'} {' and '.join(sizes)} "
                   f"(blocks of {rep['block_size']}).")
