"""What ``mesh study simulate`` does once it runs (its options: :mod:`mesh.cli.study.simulate`)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mesh.cli.outputs import check_database
from mesh.cli.progress import progress, quiet_for
from mesh.paths import portable_path
from mesh.study.locations import new_simulation_db
from mesh.study.simulate import simulate as run


def simulate(participants: int, db: str | None, effect: float, favoured: str | None, seed: int,
             config: Path | None, step_ms: float | None, concurrency: int, mode: str | None,
             layout: list[str] | None, as_json: bool) -> None:
    """The work of ``mesh study simulate`` (its options: :mod:`mesh.cli.study.simulate`)."""
    shown = db
    if db is None:
        db = new_simulation_db(seed)
        shown = "sqlite:///" + portable_path(db.removeprefix("sqlite:///"))  # $MESH_CACHE/study/simulated/...
    check_database(db)
    with progress(f"simulating {participants} participants", quiet=quiet_for(as_json)):
        res = run(participants, db, config=str(config) if config else None, effect=effect, favoured=favoured,
                  seed=seed, step_ms=step_ms, concurrency=concurrency, mode=mode,
                  layouts=[str(Path(x).resolve()) if x.endswith(".layout") else x for x in layout or []])
    zero = res["zero_soup_rounds"]
    typer.echo(json.dumps(res) if as_json else
               f"{res['completed']}/{res['participants']} simulated participants completed "
               f"({res['rounds']} rounds, {zero} without a soup) in {res['seconds']} s into {shown}")
    if zero:
        first = res["zero_soup_examples"][0]
        typer.echo(f"warning: {zero} of {res['rounds']} simulated rounds served no soup (the first: "
                   f"{first['participant']} on {first['layout']}); such games give strategy fits few subtask "
                   f"events (mesh strategies fit --skip-bad-teams leaves those teams out).", err=True)
    if res["completed"] < res["participants"]:
        raise typer.Exit(1)
