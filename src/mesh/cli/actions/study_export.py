"""What ``mesh study export`` does once it runs (its options: :mod:`mesh.cli.study.export`)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mesh.cli.outputs import check_output
from mesh.cli.progress import progress
from mesh.study.export import export as run
from mesh.study.locations import default_study_db
from mesh.study.priority import background_priority


def export(db: str | None, out: Path, priority: str) -> None:
    """The work of ``mesh study export`` (its options: :mod:`mesh.cli.study.export`)."""
    check_output(out, "--out", kind="dir")
    db = db or default_study_db()
    with progress(f"exporting {db}"):
        if priority == "background":
            background_priority()
        counts = run(db, out)
    typer.echo(json.dumps(counts))
