"""``mesh data``: import, verify, annotate, list and render the 2019 human trials."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from mesh.cli.options import choice, trial_layout
from mesh.cli.outputs import check_existing_database, check_output
from mesh.cli.progress import loading, progress, quiet_for
from mesh.errors import DataError, MeshError
from mesh.layout_names import LAYOUT_ALIASES, STUDY_LAYOUTS
from mesh.paths import atomic_write, cache_dir, datasets_dir, portable_path

app = typer.Typer(no_args_is_help=True)
_click = typer.core._click  # the click that typer >= 0.29 ships


def _check_trial_id(trial_id: str) -> None:
    """A usage error for a trial id that no trial store in the cache holds, read from the stores' index
    alone (numpy, no engine); nothing is checked before the first import (the command imports first)."""
    import numpy as np  # noqa: PLC0415  heavy: numpy, only for the stores' index

    stores = [*sorted(cache_dir().glob("trials-v*.npz")), *sorted(datasets_dir().glob("*/trials.npz"))]
    ids: list[str] = []
    for path in stores:
        try:
            with np.load(path, allow_pickle=False) as z:
                ids += [t["trial_id"] for t in json.loads(str(z["meta"]))["trials"]]
        except Exception:  # noqa: BLE001 - a damaged store: the loader says so, in one sentence
            return
    if not stores or trial_id in ids:
        return
    import difflib  # noqa: PLC0415  only for a wrong id

    near = difflib.get_close_matches(trial_id, ids, n=3, cutoff=0.6)
    hint = f"did you mean {' or '.join(near)}?" if near else f"ids look like {', '.join(ids[:3])};"
    raise typer.BadParameter(f"no trial '{trial_id}'; {hint} `mesh data list` lists them all.", param_hint="'TRIAL_ID'")


def _load(rebuild: bool = False, split: str | None = None, layouts: list[str] | None = None, quiet: bool = False):
    """The trials, read from the cache's store; fetched (with a note) and imported with a bar the first time.
    Layouts imported from a study alone (``mesh data import --study``) need no 2019 trials: nothing is fetched."""
    from mesh.data.source import source_dir  # noqa: PLC0415  heavy: numpy, the data floor
    from mesh.data.trials import _store_path, load_trials  # noqa: PLC0415  heavy: as above

    only_imported = bool(layouts) and not {LAYOUT_ALIASES.get(x, x) for x in layouts or ()} & set(STUDY_LAYOUTS)
    with progress("loading the trials", quiet=quiet):
        if (_store_path().exists() or only_imported) and not rebuild:
            return load_trials(split=split, layouts=layouts)
        try:
            source_dir(download=False)
            fetched = True
        except DataError:
            fetched = False
    if not fetched:
        with progress("fetching overcooked-ai==1.1.0 (the 2019 trials) with pip", quiet=quiet):
            source_dir()
    with progress("importing the 2019 trials", total=76, quiet=quiet) as step:
        return load_trials(split=split, layouts=layouts, rebuild=rebuild, progress=step)


def _stdout():
    return Console()


@app.command("import")
def import_(
    force: bool = typer.Option(False, "--force", help="Re-import even if the cache (or the dataset) exists."),
    study: str | None = typer.Option(None, "--study", help="A study database URL (e.g. sqlite:///study.db): import "
                                     "its games as a dataset instead of the 2019 trials."),
    name: str | None = typer.Option(None, "--name", help="With --study: the dataset's name, the prefix of its "
                                    "layout names (default: the database file's name)."),
    rounds: str = typer.Option("pair", "--rounds", callback=choice("pair", "agent", "all"), help="With --study: pair (human-human games), agent "
                               "(human-agent rounds) or all."),
    test_share: float = typer.Option(0.25, "--test-share", min=0.0, max=1.0, help="With --study: the share of teams in the test "
                                     "split (the held-out human proxy), spread over the games in played order."),
    as_json: bool = typer.Option(False, "--json", help="With --study: print the summary as JSON."),
) -> None:
    """Fetch (if needed) and import the 76 trials into the cache, or a study database's games (--study)."""
    if name is not None and study is None:
        raise _click.exceptions.UsageError("--name goes with --study DB_URL.")
    if study is not None:
        check_existing_database(study, True, "--study")
    with loading("mesh data import", quiet=quiet_for(as_json)):
        from mesh.data.trials import _store_path  # noqa: PLC0415  heavy: numpy, the data floor
        from mesh.study.trials_import import import_study  # noqa: PLC0415  heavy: SQLAlchemy, the engine
    if study is not None:
        with progress(f"importing the games of {study}", quiet=quiet_for(as_json)):
            res = import_study(study, name=name, rounds=rounds, force=force, test_share=test_share)
        if as_json:
            typer.echo(json.dumps(res))
            return
        typer.echo(f"dataset {res['dataset']}: {res['trials']} trials ({len(res['test_trials'])} test), "
                   f"{res['transitions']} transitions in {portable_path(res['path'])}")
        for lay, n in res["layouts"].items():
            typer.echo(f"  layout {lay}: {n} trials")
        return
    trials = _load(rebuild=force)
    typer.echo(f"{len(trials)} trials, {sum(t.n_steps for t in trials)} transitions in {portable_path(_store_path())}")


@app.command("verify")
def verify(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    chained: bool = typer.Option(False, "--chained", help="Also replay each trial from its start state alone."),
    layout: list[str] | None = typer.Option(None, "--layout", callback=trial_layout(), help="Only this layout "
                                            "(repeatable), e.g. an imported one (`mesh data import --study`)."),
) -> None:
    """Replay every recorded transition with the engine and count the matches."""
    with loading("mesh data verify", quiet=quiet_for(as_json)):
        from mesh.data.replay import verify as run  # noqa: PLC0415  heavy: numba, the engine
    quiet = quiet_for(as_json)
    trials = _load(layouts=layout or None, quiet=quiet)
    with progress(f"replaying {sum(t.n_steps for t in trials):,} transitions", total=len(trials), quiet=quiet) as step:
        result = run(trials, chained=chained, progress=step)
    if as_json:
        typer.echo(json.dumps(result))
        return

    table = Table(title=f"replay of the {'trials of ' + ', '.join(layout) if layout else '2019 trials'} (2019 rules)")
    for col in ("split", "trials", "transitions", "matched", "reward_matched"):
        table.add_column(col, justify="right")
    for split, row in result["per_split"].items():
        table.add_row(split, *(str(row[k]) for k in ("trials", "transitions", "matched", "reward_matched")))
    _stdout().print(table)
    typer.echo(f"serve count matches score in {result['serve_count_matches_score']} of {result['trials']} trials")
    if "order_steps" in result:  # games with hidden orders (imported from a study)
        typer.echo(f"hidden orders: the order replayed from each game's seed is the recorded one at "
                   f"{result['order_matched']} of {result['order_steps']} steps (rewards by order)")


@app.command("subtasks")
def subtasks(
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list, one object per trial."),
    protocol: str = typer.Option("all", callback=choice("all", "train", "test"), help="all (both splits) or train."),
    out: Path | None = typer.Option(None, help="Also write the team sequences (one row per subtask) as CSV."),
    layout: list[str] | None = typer.Option(None, "--layout", callback=trial_layout(), help="Only this layout "
                                            "(repeatable), e.g. an imported one (`mesh data import --study`)."),
) -> None:
    """Annotate every trial with the paper's 7 subtasks per player."""
    check_output(out, "--out")
    with loading("mesh data subtasks", quiet=quiet_for(as_json)):
        from mesh.data.subtasks import (  # noqa: PLC0415  heavy: pandas, the engine
            SUBTASKS,
            TOMATO_SUBTASKS,
            subtask_counts,
            subtask_table,
        )
    trials = _load(split=None if protocol == "all" else protocol, layouts=layout or None, quiet=quiet_for(as_json))
    with progress("annotating the subtasks", quiet=quiet_for(as_json)):
        table = subtask_table(trials)
        if out is not None:
            atomic_write(out, lambda p: table.to_csv(p, index=False))
        by_team = dict(tuple(table.groupby("team", sort=False)))
        # kitchens with tomatoes add the ingredient kind (the 2019 trials keep the 7 columns)
        tomatoes = any("T" in "".join(tr.grid) for tr in trials)
        names = SUBTASKS + TOMATO_SUBTASKS if tomatoes else SUBTASKS
        rows = [{"layout": tr.layout, "trial_id": tr.trial_id, "split": tr.split, "score": tr.score,
                 "counts": subtask_counts(by_team.get(tr.trial_id, table.iloc[:0]), names)} for tr in trials]
    if as_json:
        typer.echo(json.dumps(rows))
        return

    t = Table(title="subtasks per trial (chef 0 / chef 1)")
    more = ("tomato↑", "tomato↓", "t-soup↑", "t-soup↓", "t-serve") if tomatoes else ()
    for col in ("trial", "score", "onion↑", "onion↓", "dish↑", "dish↓", "soup↑", "soup↓", "serve", *more):
        t.add_column(col)
    for r in rows:
        c = r["counts"]
        t.add_row(r["trial_id"], str(r["score"]), *(f"{a}/{b}" for a, b in c.values()))
    _stdout().print(t)


@app.command("list")
def list_(
    layout: str | None = typer.Option(None, callback=trial_layout(), help="Only this layout."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list, one object per trial."),
) -> None:
    """List the trials: id, split, steps, recorded score."""
    trials = _load(layouts=[layout] if layout else None, quiet=quiet_for(as_json))
    if as_json:
        typer.echo(json.dumps([{"trial_id": tr.trial_id, "layout": tr.layout, "split": tr.split,
                                "steps": tr.n_steps, "score": tr.score, "soups": tr.soups} for tr in trials]))
        return
    for tr in trials:
        typer.echo(f"{tr.trial_id}\t{tr.split}\t{tr.n_steps} steps\tscore {tr.score} ({tr.soups} soup{'' if tr.soups == 1 else 's'})")


@app.command("show")
def show(
    trial_id: str = typer.Argument(..., help="A trial id, e.g. cramped_room-train-3 (see `mesh data list`)."),
    step: int = typer.Option(0, help="The step to show as ASCII / PNG."),
    png: Path | None = typer.Option(None, help="Write the state at --step as a PNG."),
    gif: Path | None = typer.Option(None, help="Write the whole trial (or --start..--stop) as an animated GIF."),
    start: int = typer.Option(0, help="First step of the GIF."),
    stop: int | None = typer.Option(None, help="Last step of the GIF (exclusive)."),
    stride: int = typer.Option(1, min=1, help="Keep every n-th step in the GIF."),
    fps: float = typer.Option(6.67, help="GIF frames per second (6.67 = the recorded 150 ms steps)."),
    scale: int | None = typer.Option(None, min=8, max=512,
                                     help="Pixels per kitchen cell (default 60 for the PNG, 45 for the GIF; multiples of 15 enlarge the 15-pixel art exactly)."),
) -> None:
    """Render a trial: ASCII to the terminal, a PNG of one step, an animated GIF."""
    check_output(png, "--png")
    check_output(gif, "--gif")
    _check_trial_id(trial_id)
    with loading("mesh data show"):
        import numpy as np  # noqa: PLC0415  heavy: numpy

        from mesh.data.trials import find_trial  # noqa: PLC0415  heavy: the data floor
        from mesh.env import render  # noqa: PLC0415  heavy: numba, Pillow
    with progress(f"loading trial {trial_id}"):
        tr = find_trial(trial_id)
    lay = tr.layout_obj
    if not 0 <= step <= tr.n_steps:
        raise MeshError(f"step {step} is outside trial '{trial_id}' (0..{tr.n_steps}).")
    # the recorded score (5 per soup), as `mesh data list` prints it
    score = np.concatenate([[0], np.cumsum(tr.recorded_reward)])

    def caption(i: int) -> str:
        return f"{tr.trial_id}  step {i}  score {int(score[i])}"

    typer.echo(render.render_ascii(lay, tr.states, game=step))
    if png is not None:
        with progress("drawing the PNG"):
            render.render_png(lay, tr.states, game=step, path=png, scale=scale or 60, caption=caption(step))
        typer.echo(f"wrote {png}")
    if gif is not None:
        stop_ = tr.n_steps + 1 if stop is None else min(stop, tr.n_steps + 1)
        if not 0 <= start < stop_ or stride < 1:
            raise MeshError(f"--start/--stop/--stride select no steps of trial '{trial_id}' (0..{tr.n_steps}).")
        idx = np.arange(start, stop_, stride)
        with progress(f"drawing {len(idx)} GIF frames"):
            render.render_gif(lay, tr.states.select(idx), gif, fps=fps / 1.0, scale=scale or 45,
                              captions=[caption(int(i)) for i in idx])
        typer.echo(f"wrote {gif} ({len(idx)} frames)")
