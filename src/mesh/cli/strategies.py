"""``mesh strategies``: recognise team strategies (HMM → Viterbi → K-means) and describe them."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import typer

from mesh.cli.ledger import invocation, say_recorded
from mesh.cli.options import choice, committed_strategies_dir, study_layout
from mesh.cli.outputs import check_output
from mesh.cli.progress import loading, progress, quiet_for
from mesh.errors import ArtifactError
from mesh.layout_names import STUDY_LAYOUTS, unknown_layout_message
from mesh.paths import cache_dir, portable_path

app = typer.Typer(no_args_is_help=True)
_click = typer.core._click  # the click that typer >= 0.29 ships


def _result_file(layout: str, protocol: str, results_dir: Path | None) -> Path:
    """The strategy result ``mesh strategies show`` reads, found from the file names alone: a layout with
    none is a usage error naming the fitted layouts, a known layout not yet fitted an error naming the
    fit that makes it (in the cache, where ``show`` looks)."""
    if results_dir is not None:
        roots = [Path(results_dir)]
    else:
        roots = [committed_strategies_dir()] if layout in STUDY_LAYOUTS else [committed_strategies_dir(),
                                                                               cache_dir() / "strategies"]
    for root in roots:
        if (root / protocol / f"{layout}.json").is_file():
            return root / protocol / f"{layout}.json"
    fitted = sorted({p.stem for root in roots for p in (root / protocol).glob("*.json")})
    where = f" in {portable_path(roots[0] / protocol)}" if results_dir is not None else ""
    if results_dir is not None or unknown_layout_message(layout):
        known = f"the fitted layouts are {', '.join(fitted)}" if fitted else "no layout is fitted there"
        raise typer.BadParameter(f"no {protocol} strategies of '{layout}'{where}; {known}.", param_hint="'LAYOUT'")
    raise ArtifactError(f"the layout {layout} has no {protocol} strategies yet; fit them with `mesh data subtasks "
                        f"--layout {layout} --out events.csv` and `mesh strategies fit --input events.csv --layout "
                        f"{layout} --protocol {protocol}` (docs/study.md).")


def _command_line(argv: list[str]) -> str:
    """The ``mesh strategies fit ...`` line as typed (argv after the program), for the saved result."""
    if "strategies" in argv:
        return "mesh " + " ".join(argv[argv.index("strategies"):])
    return "mesh strategies fit (called from Python)"


@app.command("fit")
def fit(
    layout: list[str] = typer.Option(None, "--layout", help="Layout to fit (repeatable)."),
    all_layouts: bool = typer.Option(False, "--all", help="Fit every layout (the 5 study layouts, or every layout in --input)."),
    protocol: str = typer.Option("all", "--protocol", callback=choice("all", "train"), help="all: every team (as in the paper); train: train split only."),
    input_file: Path = typer.Option(None, "--input", exists=True, dir_okay=False,
                                    help="Your own CSV/JSONL of (team, time, player, subtask) rows."),
    out: Path = typer.Option(None, "--out", help="Writes <out>/<protocol>/<layout>.json and _silhouette.png "
                             "(default: the cache, $MESH_CACHE/strategies)."),
    representation: str = typer.Option("state_index", "--representation",
                                       callback=choice("state_index", "onehot", "occupancy"), help="state_index (paper), onehot or occupancy."),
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
    if bool(layout) == all_layouts:
        raise _click.exceptions.UsageError("give either --layout NAME or --all (not both, not neither).")
    if input_file is None:  # the 2019 trials: their five layouts (with --input, the file's)
        study_layout(" (with --input, the layouts of your file)")(layout)
    wanted = None if all_layouts else list(layout)
    if out is None:
        out = cache_dir() / "strategies"
    check_output(out, "--out", kind="dir")
    with loading("mesh strategies fit", quiet=quiet_for(as_json)):
        from mesh.strategy.batch import file_sources, fit_sources, trial_sources, write_outputs  # noqa: PLC0415  heavy: sklearn, numba
        from mesh.strategy.describe import format_descriptions  # noqa: PLC0415  heavy: the strategy floor
        from mesh.strategy.heatmap import plot_silhouette_row  # noqa: PLC0415  heavy: matplotlib
        from mesh.strategy.pipeline import Settings, summary  # noqa: PLC0415  heavy: sklearn
    started = time.perf_counter()
    quiet = quiet_for(as_json)
    with progress(f"fitting strategies (protocol {protocol})", quiet=quiet) as step:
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
        step(0, description=f"fitting strategies: {len(sources)} layout(s), protocol {protocol}", total=len(sources))
        results = fit_sources(sources, protocol, settings, jobs, done=lambda name: step(
            description=f"fitting strategies: {name} done, protocol {protocol}"))
        paths = {name: write_outputs(res, out) for name, res in results.items()}
        if len(results) > 1:
            plot_silhouette_row(list(results.values()), out / protocol / "silhouette_all.png")
    elapsed = time.perf_counter() - started
    if not quiet:
        typer.echo(f"{len(results)} layout(s), protocol {protocol}, in {elapsed:.1f} s; results in "
                   f"{portable_path(out / protocol)}", err=True)
    if as_json:
        typer.echo(json.dumps({name: summary(res) for name, res in results.items()}))
        return
    for name, res in results.items():
        typer.echo(format_descriptions(res))
        typer.echo(f"  saved: {portable_path(paths[name]['json'])}, {portable_path(paths[name]['heatmap'])}\n")


@app.command("show")
def show(
    layout: str = typer.Argument(..., help="Layout whose strategies to describe (a study layout, or one that "
                                 "`mesh strategies fit` fitted)."),
    protocol: str = typer.Option("train", "--protocol", callback=choice("train", "all"),
                                  help="train (the strategies the shipped library is trained on) or all."),
    results_dir: Path = typer.Option(
        None, "--dir", exists=True, file_okay=False, help="Folder that `fit --out` wrote (default: the committed results)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the strategy descriptions as JSON."),
) -> None:
    """Print what each strategy of a fitted layout is: teams, roles, typical orders, soups."""
    _result_file(layout, protocol, results_dir)  # before anything heavy loads
    with loading("mesh strategies show", quiet=quiet_for(as_json)):
        from mesh.strategy.artefacts import committed_results_dir, load_result  # noqa: PLC0415  heavy: the strategy floor
        from mesh.strategy.describe import format_descriptions  # noqa: PLC0415  heavy: as above
    with progress(f"loading the strategies of {layout}", quiet=quiet_for(as_json)):
        result = load_result(layout, protocol, results_dir or committed_results_dir())
    if as_json:
        typer.echo(json.dumps({"layout": layout, "protocol": protocol, "strategies": result["strategies"]}))
        return
    typer.echo(format_descriptions(result))


@app.command("verify")
def verify_cmd(
    layout: list[str] = typer.Option(None, "--layout", callback=study_layout(),
                                     help="Only this layout (repeatable; default all five)."),
    protocol: list[str] = typer.Option(None, "--protocol", callback=choice("all", "train"), help="Only this protocol (repeatable; default all, train)."),
    no_stability: bool = typer.Option(False, "--no-stability", help="Skip the stability refits (faster)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Refit every committed (layout, protocol) result with its own settings and compare."""
    with loading("mesh strategies verify", quiet=quiet_for(as_json)):
        from mesh.strategy.verify import verify  # noqa: PLC0415  heavy: sklearn, numba
    with progress("refitting the committed strategies", quiet=quiet_for(as_json)) as step:
        res = verify(list(layout or []) or None, list(protocol or []) or None, stability=not no_stability,
                     progress=lambda msg: step(0, description=f"refitting the committed strategies: {msg}"))
    if as_json:
        typer.echo(json.dumps({k: res[k] for k in ("pairs", "identical", "differences", "software",
                                                    "committed_software")}))
    else:
        typer.echo(f"{res['identical']} of {res['pairs']} (layout, protocol) pairs identical to the committed results")
        for d in res["differences"]:
            typer.echo(f"  {d['protocol']}/{d['layout']}: {d['field']} committed {d['committed']} refit {d['refit']}")
    if res["identical"] != res["pairs"]:
        raise typer.Exit(1)


@app.command("assign")
def assign_cmd(
    ctx: typer.Context,
    layout: str = typer.Option(..., "--layout", callback=study_layout(), help="A study layout."),
    protocol: str = typer.Option("train", "--protocol", callback=choice("train", "all"), help="Whose strategies: train (fitted on the train split) or all."),
    split: str = typer.Option("test", "--split", callback=choice("test", "train", "all"), help="Teams to label: test, train or all."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Label each team of a split with the committed strategies (Viterbi, nearest centroid)."""
    with loading("mesh strategies assign", quiet=quiet_for(as_json)):
        from mesh.evaluate import test_ledger  # noqa: PLC0415  heavy: the evaluate floor
        from mesh.strategy.verify import assign  # noqa: PLC0415  heavy: sklearn, numba
    with progress(f"labelling the {split} teams of {layout}", quiet=quiet_for(as_json)):
        res = assign(layout, protocol, split)
    if split != "train":  # the test split's teams have been labelled
        say_recorded(test_ledger.record(invocation(ctx), [f"strategies:{protocol}"], [f"{split}-split teams"],
                                        [layout], {}, split=split))
    if as_json:
        typer.echo(json.dumps(res))
        return
    held = "in-sample" if res["in_sample"] else "held out"
    typer.echo(f"{layout} ({protocol} strategies, K = {res['k']}), {split} split, {held}:")
    for team, k in res["teams"].items():
        typer.echo(f"  {team}: strategy {k}")
    for team, why in res["skipped"].items():
        typer.echo(f"  {team}: not placed ({why})")
