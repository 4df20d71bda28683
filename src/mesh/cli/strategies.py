"""``mesh strategies``: recognise team strategies (HMM → Viterbi → K-means) and describe them."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call
from mesh.cli.options import choice

app = typer.Typer(no_args_is_help=True)


@app.command("fit")
def fit(
    layout: list[str] = typer.Option(None, "--layout", help="Layout to fit (repeatable)."),
    all_layouts: bool = typer.Option(False, "--all", help="Fit every layout (the 5 study layouts, or every layout in --input)."),
    protocol: str = typer.Option("all", "--protocol", callback=choice("all", "train"), help="all: every team (as in the paper); train: train split only."),
    input_file: Path = typer.Option(None, "--input", help="Your own CSV/JSONL of (team, time, player, subtask) rows."),
    out: Path = typer.Option(None, "--out", help="Writes <out>/<protocol>/<layout>.json and _silhouette.png "
                             "(default: the cache, $MESH_CACHE/strategies)."),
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
    call("mesh.cli.actions.strategies:fit", **locals())


@app.command("show")
def show(
    layout: str = typer.Argument(..., help="Layout whose strategies to describe."),
    protocol: str = typer.Option("train", "--protocol", callback=choice("train", "all"),
                                  help="train (the strategies the shipped library is trained on) or all."),
    results_dir: Path = typer.Option(
        None, "--dir", help="Folder that `fit --out` wrote (default: the committed results)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the strategy descriptions as JSON."),
) -> None:
    """Print what each strategy of a fitted layout is: teams, roles, typical orders, soups."""
    call("mesh.cli.actions.strategies:show", **locals())


@app.command("verify")
def verify_cmd(
    layout: list[str] = typer.Option(None, "--layout", help="Only this layout (repeatable; default all five)."),
    protocol: list[str] = typer.Option(None, "--protocol", callback=choice("all", "train"), help="Only this protocol (repeatable; default all, train)."),
    no_stability: bool = typer.Option(False, "--no-stability", help="Skip the stability refits (faster)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Refit every committed (layout, protocol) result with its own settings and compare."""
    call("mesh.cli.actions.strategies:verify_cmd", **locals())


@app.command("assign")
def assign_cmd(
    ctx: typer.Context,
    layout: str = typer.Option(..., "--layout", help="A study layout."),
    protocol: str = typer.Option("train", "--protocol", callback=choice("train", "all"), help="Whose strategies: train (fitted on the train split) or all."),
    split: str = typer.Option("test", "--split", callback=choice("test", "train", "all"), help="Teams to label: test, train or all."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Label each team of a split with the committed strategies (Viterbi, nearest centroid)."""
    call("mesh.cli.actions.strategies:assign_cmd", **locals())
