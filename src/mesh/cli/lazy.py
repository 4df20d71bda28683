"""Commands loaded on demand: the one place where the command line defers imports.

A command group made by :func:`lazy_group` names some of its commands in a table, ``name ->
("module:attribute", help)``. Listing the group (``mesh --help``) shows the table's help strings
and imports nothing; running a command, or asking for its help, imports its module then (behind a
progress spinner, so a command never sits silent while torch or Starlette load). Every module
under ``mesh.cli`` can therefore import what it needs at its top: importing every floor at
start-up would make ``mesh --help`` take about 7 s of CPU instead of 0.5 s.

:func:`call` defers a command's work the same way: a command's module holds only its typer
signature and hands the parsed options to ``mesh.cli.actions.<name>``, imported when the command
runs, so ``mesh <command> --help`` imports no work either. :func:`load` is the same deferral for a
library that a command needs only after a quick check (``mesh study serve`` binds its address before
it loads the server).
"""

from __future__ import annotations

import importlib
import importlib.util
from difflib import get_close_matches
from typing import Any

import typer
from typer._click.globals import get_current_context  # typer >= 0.29's own click, as below

from mesh.cli.progress import progress, quiet_for

_click = typer.core._click  # the click that typer >= 0.29 ships and builds its commands with
QUIET = "mesh.quiet"  # ctx.meta key: no spinner for this command line (--json to a pipe, --no-progress)


def load(target: str) -> Any:
    """The object that ``"package.module:attribute"`` names, its module imported now."""
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


def call(target: str, **params: Any) -> Any:
    """Run a command's work: the function ``"package.module:function"`` names, called with the command's
    parameters, its module imported now, behind the ``loading mesh <command>`` spinner.

    A command's module holds only its typer signature and calls this (``call(target, **locals())``
    first thing in the function), so that ``mesh <command> --help`` imports no work; the work lives in
    :mod:`mesh.cli.actions`.
    """
    ctx = get_current_context(silent=True)
    path = ctx.command_path if ctx is not None else target
    quiet = bool(ctx.meta.get(QUIET, False)) if ctx is not None else True
    with progress(f"loading {path}", quiet=quiet):
        work = load(target)
    return work(**params)


def _as_command(obj: Any, name: str, help: str | None) -> _click.Command:
    """The click command of a typer sub-app or command function, named as the table says (and described,
    unless ``help`` is None: then its docstring describes it)."""
    outer = typer.Typer()
    if isinstance(obj, typer.Typer):
        outer.add_typer(obj, name=name, help=help)
    else:
        outer.command(name=name, help=help)(obj)

    @outer.callback()
    def _group() -> None:  # a callback makes `outer` a group even with one command
        """Holds the one command."""

    return typer.main.get_command(outer).commands[name]


class LazyGroup(typer.core.TyperGroup):
    """A typer group whose tabled commands are imported when they run or show their own help."""

    table: dict[str, tuple[str, str]] = {}
    help_from_table = True  # the table's line is also the command's help (else its docstring is)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._loaded: dict[str, _click.Command] = {}
        self._listing = False
        self._quiet = False

    def list_commands(self, ctx: _click.Context) -> list[str]:
        # a tabled module that is absent (a partial install) is left out, as if it had no command
        tabled = [n for n, (target, _) in self.table.items()
                  if importlib.util.find_spec(target.partition(":")[0]) is not None]
        return [*super().list_commands(ctx), *tabled]

    def get_command(self, ctx: _click.Context, cmd_name: str) -> _click.Command | None:
        if cmd_name not in self.table:
            return super().get_command(ctx, cmd_name)
        target, help = self.table[cmd_name]
        if self._listing:  # the group's own help: the table's line, nothing imported
            return typer.core.TyperCommand(name=cmd_name, help=help)
        if cmd_name not in self._loaded:
            with progress(f"loading mesh {' '.join([*ctx.command_path.split()[1:], cmd_name])}", quiet=self._quiet):
                self._loaded[cmd_name] = _as_command(load(target), cmd_name, help if self.help_from_table else None)
        return self._loaded[cmd_name]

    def resolve_command(self, ctx: _click.Context, args: list[str]) -> tuple[str | None, _click.Command | None,
                                                                            list[str]]:
        # no spinner where the command itself would show no progress
        self._quiet = quiet_for("--json" in args) or "--no-progress" in args
        ctx.meta[QUIET] = self._quiet or bool(ctx.meta.get(QUIET))  # for the command's work (call)
        try:
            return self._click_resolve_command(ctx, args)
        except _click.exceptions.UsageError as exc:  # typer's suggestion, over the tabled names too
            matches = get_close_matches(args[0], self.list_commands(ctx)) if args else []
            if self.suggest_commands and matches:
                exc.message = f"{exc.message.rstrip('.')}. Did you mean {', '.join(repr(m) for m in matches)}?"
            raise

    def format_help(self, ctx: _click.Context, formatter: _click.HelpFormatter) -> None:
        self._listing = True
        try:
            super().format_help(ctx, formatter)
        finally:
            self._listing = False


def lazy_group(table: dict[str, tuple[str, str]], help_from_table: bool = True) -> type[LazyGroup]:
    """A :class:`LazyGroup` class (for ``typer.Typer(cls=...)``) whose commands ``table`` names.

    With ``help_from_table`` False the table's line is only what the group's help lists (it must be
    the first line of the command's docstring, which ``mesh <command> --help`` shows).
    """
    return type("LazyGroup", (LazyGroup,), {"table": table, "help_from_table": help_from_table})
