"""``mesh ledger``: list the evaluations that touched the test split (:mod:`mesh.evaluate.test_ledger`),
and :func:`invocation`, the command line such an evaluation records."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import typer

from mesh.cli.progress import loading, quiet_for
from mesh.paths import portable_path

_click = typer.core._click


def _word(value: object) -> str:
    """An option's value as the recorded command line writes it, quoted for a shell: a path as
    :func:`portable_path` names it, its ``~`` or ``$MESH_CACHE`` left for the shell to expand."""
    if not isinstance(value, Path):
        return shlex.quote(str(value))
    text = portable_path(value)
    for symbol in ("~", "$MESH_CACHE"):
        if text == symbol or text.startswith(symbol + "/"):
            rest = text[len(symbol):]
            return symbol + (shlex.quote(rest) if rest else "")
    return shlex.quote(text)


def invocation(ctx: _click.Context) -> str:
    """The running command as a command line: its path (``mesh evaluate``) and every option whose value
    is not its default, long spelling first (the same line whether typed or called from Python), paths
    named by :func:`portable_path` (``$MESH_CACHE/...``, ``~/...``)."""
    words = [shlex.quote(w) for w in ctx.command_path.split()]
    for param in ctx.command.params:
        if not param.expose_value or param.name not in ctx.params:
            continue
        value, default = ctx.params[param.name], param.default
        if value is None or value == default or (param.multiple and not value and not default):
            continue
        flag = max(param.opts, key=len)
        if getattr(param, "is_flag", False):
            off = max(param.secondary_opts, key=len) if param.secondary_opts else None
            if value:
                words.append(flag)
            elif off is not None:
                words.append(off)
        elif param.multiple:
            for item in value:
                words += [flag, _word(item)]
        else:
            words += [flag, _word(value)]
    return " ".join(words)


def say_recorded(path: Path) -> None:
    """Tell the user (stderr) that the run reached the test split and which ledger holds its line."""
    typer.echo(f"note: this run touched the test split; its line is in {portable_path(path)} (mesh ledger "
               "lists it).", err=True)


def command(
    file: Path | None = typer.Option(None, "--file", exists=True, dir_okay=False, help="Read this ledger (default $MESH_TEST_LEDGER, else the "
                                     "checkout's benchmarks/test_ledger.jsonl and your $MESH_CACHE/test_ledger.jsonl)."),
    as_json: bool = typer.Option(False, "--json", help="Print the lines as one JSON list."),
) -> None:
    """List every evaluation that touched the test split: date, commit, candidates, partners, command."""
    with loading("mesh ledger", quiet=quiet_for(as_json)):
        from mesh.evaluate.test_ledger import ledgers, read, summary_line  # noqa: PLC0415  heavy: the evaluate floor

    paths = [file] if file is not None else ledgers()
    rows = [row for path in paths for row in read(path)]
    where = " and ".join(portable_path(p) for p in paths)
    if as_json:
        typer.echo(json.dumps(rows))
        return
    if not rows:
        typer.echo(f"no evaluation has touched the test split yet ({where}).")
        return
    for row in rows:
        typer.echo(summary_line(row))
    candidates = sorted({a for row in rows for a in row.get("agents") or []})
    typer.echo(f"{len(rows)} evaluations in {where}; {len(candidates)} candidates reached the test split: "
               + ", ".join(candidates))
