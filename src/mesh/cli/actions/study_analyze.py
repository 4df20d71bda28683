"""What ``mesh study analyze`` does once it runs (its options: :mod:`mesh.cli.study.analyze`)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mesh.analysis.options import AnalysisOptions
from mesh.analysis.report import analyze_db
from mesh.cli.outputs import check_output
from mesh.cli.progress import progress, quiet_for
from mesh.errors import MeshError
from mesh.provenance import file_digest
from mesh.study.locations import default_study_db


def analyze(db: str | None, out: Path, as_json: bool, alpha: float, gg: str, mauchly: str,
            key_press_stat: str, eta_squared: str, config: Path | None, include_out_of_design: bool) -> None:
    """The work of ``mesh study analyze`` (its options: :mod:`mesh.cli.study.analyze`)."""
    check_output(out, "--out", kind="dir")
    try:
        options = AnalysisOptions(alpha=alpha, gg=gg, mauchly=mauchly, key_press_stat=key_press_stat,
                                  eta_squared=eta_squared, include_out_of_design=include_out_of_design)
    except MeshError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    digests = {}
    if config is not None:
        if not config.is_file():
            typer.echo(f"error: the study config '{config}' does not exist.", err=True)
            raise typer.Exit(2)
        digests["study_config"] = file_digest(config)
    db = db or default_study_db()
    with progress(f"analysing {db}", quiet=quiet_for(as_json)):
        result = analyze_db(db, out, options=options, digests=digests)
    if as_json:
        typer.echo(json.dumps(result, default=str))
    else:
        bal = result.get("balance")
        if bal is not None:
            off = [f for f, ok in bal["balanced"].items() if not ok]
            typer.echo(f"{bal['participants']} participants analysed: "
                       + ("balanced in every cell family" if not off else "unbalanced in " + ", ".join(off)))
        if result.get("out_of_design"):
            typer.echo(f"{len(result['out_of_design'])} finisher(s) without a slot of their own not analysed "
                       f"(--include-out-of-design adds them): {', '.join(result['out_of_design'])}")
        typer.echo(f"analysis written to {out}")
