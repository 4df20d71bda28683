"""``mesh study export``: a study database as CSV/Parquet tables and a trial store."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mesh.cli.options import choice
from mesh.cli.outputs import check_existing_database, check_output
from mesh.cli.progress import loading, progress


def export(
    db: str | None = typer.Option(None, "--db", help="Database URL (default: $MESH_CACHE/study/study.db, "
                                  "where mesh study serve stores)."),
    out: Path = typer.Option(..., "--out", help="Folder for the CSV/Parquet tables and trials.npz."),
    priority: str = typer.Option("background", "--priority", callback=choice("background", "normal"),
                                 help="background (nice +5: a running study's games come first) "
                                      "or normal."),
) -> None:
    """Write every table as CSV and Parquet, and the played rounds as a trial store (trials.npz)."""
    from mesh.study.locations import default_study_db  # noqa: PLC0415  the study floor's paths (light)

    given, db = db is not None, db or default_study_db()
    check_existing_database(db, given)
    check_output(out, "--out", kind="dir")
    with loading("mesh study export"):
        from mesh.study.export import export as run  # noqa: PLC0415  heavy: pandas, SQLAlchemy
        from mesh.study.priority import background_priority  # noqa: PLC0415  heavy: as above
    with progress(f"exporting {db}"):
        if priority == "background":
            background_priority()
        counts = run(db, out)
    typer.echo(json.dumps(counts))
