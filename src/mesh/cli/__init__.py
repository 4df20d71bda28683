"""The ``mesh`` command line: one typer app with a command (or group) per stage of the data flow.

Each command's options are its typer signature and its work is the same function's body, which
imports the heavy floors (torch, numba, the server) only when it runs, so that ``mesh --help`` and
every ``mesh <command> --help`` import none of them. Errors a user can cause
(:class:`mesh.errors.MeshError`) are printed as one sentence and the process exits with status 1,
usage errors in one line with status 2, without a traceback.
"""

from __future__ import annotations

import gc
import sys

import typer

from mesh import __version__
from mesh.cli import (
    bench,
    data,
    demo,
    evaluate,
    ledger,
    play,
    reproduce,
    run,
    strategies,
    study,
    train,
    watch,
)
from mesh.errors import MeshError

# typer 0.29's rich help prints the Python type after every option, `<bool>` after flags too, as if they
# took a value; a flag shows no type (the one place typer lets a program choose what a parameter shows).
_display_type_rich = typer.core.TyperOption.display_type_rich


def _no_type_for_flags(self: typer.core.TyperOption, ctx) -> str | None:
    return None if self.is_flag else _display_type_rich(self, ctx)


typer.core.TyperOption.display_type_rich = _no_type_for_flags

app = typer.Typer(
    name="mesh",
    help="MESH: human-AI coordination by strategy matching.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)

# The commands, one line each: (the function or sub-app, its name, the line `mesh --help` lists, which is
# also the command's own help). Commands come before groups, as typer lists them.
app.command("train", help="Train the policy library (BC, IRL, PPO).")(train.command)
app.command("evaluate", help="Evaluate agents with partners in simulation.")(evaluate.command)
app.command("reproduce", help="Run the whole MESH pipeline and write the report.")(reproduce.command)
app.command("ledger", help="List the evaluations that touched the test split.")(ledger.command)
app.command("demo", help="See MESH adapt: MESH and the baseline with partners of known strategy.")(demo.command)
app.command("watch", help="Watch an agent play with a partner: its belief live, a table, a GIF.")(watch.command)
app.command("play", help="Play with an agent (or watch two) in the browser, on this machine.")(play.command)
app.add_typer(data.app, name="data", help="Import, verify, annotate and render the 2019 human trials.")
app.add_typer(strategies.app, name="strategies", help="Recognise team strategies (HMM, Viterbi, K-means).")
app.add_typer(study.app, name="study", help="Run and analyse the browser user study.")
app.add_typer(bench.app, name="bench", help="Benchmarks, printed as side-by-side ratios.")
app.add_typer(run.app, name="run", help="Run an experiment of the paper or the project (mesh.experiments).")


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"mesh {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """MESH: human-AI coordination by strategy matching."""


def _command_path(argv: list[str]) -> str:
    """``mesh data show`` for argv ``data show x --step 3``: the (sub-)command that the words name."""
    command = typer.main.get_command(app)
    path = ["mesh"]
    for word in argv:
        if word.startswith("-") or not isinstance(command, typer.core.TyperGroup):
            break
        sub = command.get_command(typer.core._click.Context(command), word)
        if sub is None:
            break
        command, path = sub, [*path, word]
    return " ".join(path)


def _usage_line(exc: typer.TyperException, argv: list[str]) -> str:
    """click's message of a usage error on one line, with the help command of the sub-command."""
    message = " ".join(exc.format_message().split())
    if message and message[-1] not in ".?!":
        message += "."
    ctx = getattr(exc, "ctx", None)
    path = ctx.command_path if ctx is not None else _command_path(argv)
    return f"error: {message} Try '{path} --help' for help."


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``mesh`` console script: every error a user can cause ends in one line.

    Usage errors (unknown command or option, bad or missing value) exit with status 2, other errors
    with status 1. typer >= 0.29 ships its own click (``typer._click``), whose exceptions all derive
    from :class:`typer.TyperException`; the commands run in click's non-standalone mode so that
    they reach this function instead of click's multi-line report.
    """
    try:
        _run(argv)
    finally:
        if argv is None:  # the console script, about to exit (not a caller that goes on, such as a test)
            # The interpreter's last collections over the many objects torch, numba and the models leave
            # took seconds after the output (4 s of a 16 s `mesh evaluate` on a busy machine); frozen
            # objects are not scanned, so the prompt comes back at once.
            gc.freeze()


def _run(argv: list[str] | None) -> None:
    try:
        code = app(args=argv, prog_name="mesh", standalone_mode=False)
    except MeshError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(1)
    except typer.TyperException as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":  # `mesh` or `mesh data` alone: typer printed the help
            if exc.format_message().strip():
                exc.show()
        elif getattr(exc, "exit_code", 1) == 2:  # click's UsageError and its subclasses
            typer.echo(_usage_line(exc, sys.argv[1:] if argv is None else argv), err=True)
        else:
            typer.echo(f"error: {' '.join(exc.format_message().split())}", err=True)
        sys.exit(getattr(exc, "exit_code", 1))
    except typer.Abort:
        typer.echo("aborted", err=True)
        sys.exit(1)
    except OSError as exc:
        if exc.filename is None:  # not about a file the user named: a bug, keep the traceback
            raise
        typer.echo(f"error: cannot use {exc.filename}: {exc.strerror or exc}.", err=True)
        sys.exit(1)
    # In non-standalone mode click returns the code of a typer.Exit (e.g. 0 after --help).
    sys.exit(code if isinstance(code, int) and not isinstance(code, bool) else 0)
