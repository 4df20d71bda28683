"""The ``mesh`` command line: one typer app with a sub-app per stage of the data flow.

Each sub-app lives in its own module (``mesh.cli.<name>``) and imports heavy libraries inside its
commands, so ``mesh --help`` stays fast. Errors a user can cause (:class:`mesh.errors.MeshError`)
are printed as one sentence and the process exits with status 1, without a traceback.
"""

from __future__ import annotations

import importlib
import sys

import typer

from mesh.errors import MeshError

app = typer.Typer(
    name="mesh",
    help="MESH: human-AI coordination by strategy matching.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)

# (module, command group name, help); a module that is missing is skipped so that partial
# installs still give a working CLI.
_SUBAPPS = [
    ("mesh.cli.data", "data", "Import, verify, annotate and render the 2019 human trials."),
    ("mesh.cli.strategies", "strategies", "Recognise team strategies (HMM, Viterbi, K-means)."),
    ("mesh.cli.train", "train", "Train the policy library (BC, IRL, PPO)."),
    ("mesh.cli.evaluate", "evaluate", "Evaluate agents with partners in simulation."),
    ("mesh.cli.study", "study", "Run and analyse the browser user study."),
    ("mesh.cli.bench", "bench", "Benchmarks, printed as side-by-side ratios."),
    ("mesh.cli.reproduce", "reproduce", "Run the whole MESH pipeline and write the report."),
]

for _module, _name, _help in _SUBAPPS:
    try:
        _mod = importlib.import_module(_module)
    except ModuleNotFoundError as exc:  # only skip when the sub-app module itself is absent
        if exc.name != _module:
            raise
        continue
    if isinstance(getattr(_mod, "app", None), typer.Typer):
        app.add_typer(_mod.app, name=_name, help=_help)
    elif callable(getattr(_mod, "command", None)):
        app.command(name=_name, help=_help)(_mod.command)


def main() -> None:
    """Entry point of the ``mesh`` console script."""
    try:
        code = app(standalone_mode=False)  # a command's typer.Exit(n) comes back as n in this mode
        if isinstance(code, int) and code:
            sys.exit(code)
    except MeshError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(1)
    except (typer.Exit, SystemExit) as exc:
        code = getattr(exc, "exit_code", getattr(exc, "code", 0))
        sys.exit(code if isinstance(code, int) else 1)
    except typer.Abort:
        typer.echo("aborted", err=True)
        sys.exit(1)
    except Exception as exc:  # click usage errors (typer >= 0.2x raises those of its own click copy)
        import click

        usage = (click.exceptions.ClickException, getattr(typer, "TyperException", click.exceptions.ClickException))
        if isinstance(exc, usage) and hasattr(exc, "show") and hasattr(exc, "exit_code"):
            exc.show()
            sys.exit(exc.exit_code)
        raise
