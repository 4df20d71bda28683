"""``mesh strategies``: recognise team strategies (HMM → Viterbi → K-means) and describe them."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import typer

app = typer.Typer(no_args_is_help=True)


def _stderr():
    from rich.console import Console

    return Console(stderr=True)


def _command_line(argv: list[str]) -> str:
    """The ``mesh strategies fit ...`` line as typed (argv after the program), for the saved result."""
    if "strategies" in argv:
        return "mesh " + " ".join(argv[argv.index("strategies"):])
    return "mesh strategies fit (called from Python)"


@app.command("fit")
def fit(
    layout: list[str] = typer.Option(None, "--layout", help="Layout to fit (repeatable)."),
    all_layouts: bool = typer.Option(False, "--all", help="Fit every layout (the 5 study layouts, or every layout in --input)."),
    protocol: str = typer.Option("all", "--protocol", help="all: every team (as in the paper); train: train split only."),
    input_file: Path = typer.Option(None, "--input", help="Your own CSV/JSONL of (team, time, player, subtask) rows."),
    out: Path = typer.Option(Path("strategies"), "--out", help="Writes <out>/<protocol>/<layout>.json and _silhouette.png."),
    representation: str = typer.Option("state_index", "--representation", help="state_index (paper), onehot or occupancy."),
    restarts: int = typer.Option(5, "--restarts", help="Baum–Welch random restarts per N."),
    screen_iter: int = typer.Option(0, "--screen-iter", help="If > 0: EM iterations each restart gets before only the best goes on (default 0: every restart to convergence)."),
    seed: int = typer.Option(0, "--seed", help="The seed every other seed derives from."),
    stability_seeds: int = typer.Option(10, "--stability-seeds", help="Refits for the stability ARI (0: skip)."),
    min_length: int = typer.Option(10, "--min-length", help="Fewest subtask events a team needs."),
    skip_bad_teams: bool = typer.Option(False, "--skip-bad-teams", help="Leave out (and list) teams with too few events instead of stopping."),
    subtasks: str = typer.Option(None, "--subtasks", help="Comma-separated subtask names that fix the alphabet of --input."),
    jobs: int = typer.Option(1, "--jobs", help="Layouts fitted in parallel processes."),
    as_json: bool = typer.Option(False, "--json", help="Print only one JSON object (keyed by layout) on stdout."),
) -> None:
    """Fit the recogniser over the (N, K) grid for one or all layouts and save the results."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from mesh.cli.outputs import check_output
    from mesh.strategy.batch import file_sources, fit_sources, trial_sources, write_outputs
    from mesh.strategy.describe import format_descriptions
    from mesh.strategy.errors import StrategyError
    from mesh.strategy.heatmap import plot_silhouette_row
    from mesh.strategy.pipeline import Settings, summary

    if bool(layout) == all_layouts:
        raise StrategyError("Give either --layout NAME or --all (not both, not neither).")
    check_output(out, "--out", kind="dir")
    wanted = None if all_layouts else list(layout)
    started = time.perf_counter()
    if input_file is not None:
        names = [s.strip() for s in subtasks.split(",")] if subtasks else None
        sources = file_sources(input_file, protocol, wanted, subtasks=names)
    else:
        sources = trial_sources(protocol, wanted)
    settings = Settings(
        representation=representation, n_restarts=restarts, random_state=seed, screen_iter=screen_iter or None,
        n_stability_seeds=stability_seeds, min_length=min_length,
        on_bad_team="skip" if skip_bad_teams else "raise",
        extra={"command": _command_line(sys.argv)},
    )
    console = _stderr()
    with Progress(TextColumn("fitting strategies"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"),
                  TimeElapsedColumn(), console=console, transient=as_json) as bar:
        task = bar.add_task("", total=len(sources))
        results = fit_sources(sources, protocol, settings, jobs,
                              done=lambda name: bar.update(task, advance=1, description=name))
    paths = {name: write_outputs(res, out) for name, res in results.items()}
    if len(results) > 1:
        plot_silhouette_row(list(results.values()), out / protocol / "silhouette_all.png")
    elapsed = time.perf_counter() - started
    console.print(f"{len(results)} layout(s), protocol {protocol}, in {elapsed:.1f} s; results in {out / protocol}")
    if as_json:
        typer.echo(json.dumps({name: summary(res) for name, res in results.items()}))
        return
    for name, res in results.items():
        typer.echo(format_descriptions(res))
        typer.echo(f"  saved: {paths[name]['json']}, {paths[name]['heatmap']}\n")


@app.command("show")
def show(
    layout: str = typer.Argument(..., help="Layout whose strategies to describe."),
    protocol: str = typer.Option("all", "--protocol", help="all or train."),
    results_dir: Path = typer.Option(
        None, "--dir", help="Folder that `fit --out` wrote (default: ./strategies if it has the layout, else the committed results)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the strategy descriptions as JSON."),
) -> None:
    """Print what each strategy of a fitted layout is: teams, roles, typical orders, soups."""
    from mesh.strategy.artefacts import committed_results_dir, load_result, result_path
    from mesh.strategy.describe import format_descriptions

    root = results_dir
    if root is None:
        local = Path("strategies")
        root = local if result_path(local, layout, protocol).is_file() else committed_results_dir()
    result = load_result(layout, protocol, root)
    if as_json:
        typer.echo(json.dumps({"layout": layout, "protocol": protocol, "strategies": result["strategies"]}))
        return
    typer.echo(format_descriptions(result))
