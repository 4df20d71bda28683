"""``mesh study export``: a study database as CSV/Parquet tables and a trial store."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call
from mesh.cli.options import choice


def export(
    db: str | None = typer.Option(None, "--db", help="Database URL (default: $MESH_CACHE/study/study.db, "
                                  "where mesh study serve stores)."),
    out: Path = typer.Option(..., "--out", help="Folder for the CSV/Parquet tables and trials.npz."),
    priority: str = typer.Option("background", "--priority", callback=choice("background", "normal"),
                                 help="background (nice +5: a running study's games come first) "
                                      "or normal."),
) -> None:
    """Write every table as CSV and Parquet, and the played rounds as a trial store (trials.npz)."""
    call("mesh.cli.actions.study_export:export", **locals())
