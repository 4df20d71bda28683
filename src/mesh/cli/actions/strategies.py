"""What the ``mesh strategies`` commands do once they run (their options: :mod:`mesh.cli.strategies`)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import typer

from mesh.cli.actions.ledger import invocation
from mesh.cli.outputs import check_output
from mesh.cli.progress import progress, quiet_for
from mesh.errors import MeshError
from mesh.evaluate import test_ledger
from mesh.paths import cache_dir, portable_path
from mesh.strategy.artefacts import committed_results_dir, load_result
from mesh.strategy.batch import file_sources, fit_sources, trial_sources, write_outputs
from mesh.strategy.describe import format_descriptions
from mesh.strategy.heatmap import plot_silhouette_row
from mesh.strategy.pipeline import Settings, summary
from mesh.strategy.verify import assign, verify


def _command_line(argv: list[str]) -> str:
    """The ``mesh strategies fit ...`` line as typed (argv after the program), for the saved result."""
    if "strategies" in argv:
        return "mesh " + " ".join(argv[argv.index("strategies"):])
    return "mesh strategies fit (called from Python)"


def fit(layout: list[str], all_layouts: bool, protocol: str, input_file: Path, out: Path,
        representation: str, restarts: int, screen_iter: int, seed: int, stability_seeds: int,
        min_length: int, skip_bad_teams: bool, subtasks: str, jobs: int, as_json: bool) -> None:
    """The work of ``mesh strategies fit`` (its options: :mod:`mesh.cli.strategies`)."""
    if bool(layout) == all_layouts:
        raise MeshError("Give either --layout NAME or --all (not both, not neither).")
    wanted = None if all_layouts else list(layout)
    if out is None:
        out = cache_dir() / "strategies"
    check_output(out, "--out", kind="dir")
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


def show(layout: str, protocol: str, results_dir: Path, as_json: bool) -> None:
    """The work of ``mesh strategies show`` (its options: :mod:`mesh.cli.strategies`)."""
    with progress(f"loading the strategies of {layout}", quiet=quiet_for(as_json)):
        result = load_result(layout, protocol, results_dir or committed_results_dir())
    if as_json:
        typer.echo(json.dumps({"layout": layout, "protocol": protocol, "strategies": result["strategies"]}))
        return
    typer.echo(format_descriptions(result))


def verify_cmd(layout: list[str], protocol: list[str], no_stability: bool, as_json: bool) -> None:
    """The work of ``mesh strategies verify`` (its options: :mod:`mesh.cli.strategies`)."""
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


def assign_cmd(ctx: typer.Context, layout: str, protocol: str, split: str, as_json: bool) -> None:
    """The work of ``mesh strategies assign`` (its options: :mod:`mesh.cli.strategies`)."""
    with progress(f"labelling the {split} teams of {layout}", quiet=quiet_for(as_json)):
        res = assign(layout, protocol, split)
    if split != "train":  # the test split's teams have been labelled
        test_ledger.record(invocation(ctx), [f"strategies:{protocol}"], [f"{split}-split teams"], [layout], {},
                           split=split)
    if as_json:
        typer.echo(json.dumps(res))
        return
    held = "in-sample" if res["in_sample"] else "held out"
    typer.echo(f"{layout} ({protocol} strategies, K = {res['k']}), {split} split, {held}:")
    for team, k in res["teams"].items():
        typer.echo(f"  {team}: strategy {k}")
    for team, why in res["skipped"].items():
        typer.echo(f"  {team}: not placed ({why})")
