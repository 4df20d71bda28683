"""``mesh data``: import, verify, annotate, list and render the 2019 human trials."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call
from mesh.cli.options import choice

app = typer.Typer(no_args_is_help=True)


@app.command("import")
def import_(
    force: bool = typer.Option(False, "--force", help="Re-import even if the cache (or the dataset) exists."),
    study: str | None = typer.Option(None, "--study", help="A study database URL (e.g. sqlite:///study.db): import "
                                     "its games as a dataset instead of the 2019 trials."),
    name: str | None = typer.Option(None, "--name", help="With --study: the dataset's name, the prefix of its "
                                    "layout names (default: the database file's name)."),
    rounds: str = typer.Option("pair", "--rounds", help="With --study: pair (human-human games), agent "
                               "(human-agent rounds) or all."),
    test_share: float = typer.Option(0.25, "--test-share", help="With --study: the share of teams in the test "
                                     "split (the held-out human proxy), spread over the games in played order."),
    as_json: bool = typer.Option(False, "--json", help="With --study: print the summary as JSON."),
) -> None:
    """Fetch (if needed) and import the 76 trials into the cache, or a study database's games (--study)."""
    call("mesh.cli.actions.data:import_", **locals())


@app.command("verify")
def verify(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    chained: bool = typer.Option(False, "--chained", help="Also replay each trial from its start state alone."),
    layout: list[str] | None = typer.Option(None, "--layout", help="Only this layout (repeatable), e.g. an "
                                            "imported one (`mesh data import --study`)."),
) -> None:
    """Replay every recorded transition with the engine and count the matches."""
    call("mesh.cli.actions.data:verify", **locals())


@app.command("subtasks")
def subtasks(
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list, one object per trial."),
    protocol: str = typer.Option("all", callback=choice("all", "train", "test"), help="all (both splits) or train."),
    out: Path | None = typer.Option(None, help="Also write the team sequences (one row per subtask) as CSV."),
    layout: list[str] | None = typer.Option(None, "--layout", help="Only this layout (repeatable), e.g. an "
                                            "imported one (`mesh data import --study`)."),
) -> None:
    """Annotate every trial with the paper's 7 subtasks per player."""
    call("mesh.cli.actions.data:subtasks", **locals())


@app.command("list")
def list_(
    layout: str | None = typer.Option(None, help="Only this layout."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list, one object per trial."),
) -> None:
    """List the trials: id, split, steps, recorded score."""
    call("mesh.cli.actions.data:list_", **locals())


@app.command("show")
def show(
    trial_id: str = typer.Argument(..., help="A trial id, e.g. cramped_room-train-3 (see `mesh data list`)."),
    step: int = typer.Option(0, help="The step to show as ASCII / PNG."),
    png: Path | None = typer.Option(None, help="Write the state at --step as a PNG."),
    gif: Path | None = typer.Option(None, help="Write the whole trial (or --start..--stop) as an animated GIF."),
    start: int = typer.Option(0, help="First step of the GIF."),
    stop: int | None = typer.Option(None, help="Last step of the GIF (exclusive)."),
    stride: int = typer.Option(1, help="Keep every n-th step in the GIF."),
    fps: float = typer.Option(6.67, help="GIF frames per second (6.67 = the recorded 150 ms steps)."),
    scale: int | None = typer.Option(None, min=8, max=512,
                                     help="Pixels per kitchen cell (default 60 for the PNG, 45 for the GIF; multiples of 15 enlarge the 15-pixel art exactly)."),
) -> None:
    """Render a trial: ASCII to the terminal, a PNG of one step, an animated GIF."""
    call("mesh.cli.actions.data:show", **locals())
