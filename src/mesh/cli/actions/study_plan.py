"""What ``mesh study plan`` does once it runs (its options: :mod:`mesh.cli.study.plan`)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mesh.cli.progress import progress, quiet_for
from mesh.study.config import load_config
from mesh.study.design import plan_report


def plan(participants: int, config: Path | None, as_json: bool) -> None:
    """The work of ``mesh study plan`` (its options: :mod:`mesh.cli.study.plan`)."""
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
