"""``mesh ledger``: list the evaluations that touched the test split (:mod:`mesh.evaluate.test_ledger`)."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call


def command(
    file: Path | None = typer.Option(None, "--file", help="Read this ledger (default $MESH_TEST_LEDGER, else the "
                                     "checkout's benchmarks/test_ledger.jsonl)."),
    as_json: bool = typer.Option(False, "--json", help="Print the lines as one JSON list."),
) -> None:
    """List every evaluation that touched the test split: date, commit, candidates, partners, command."""
    call("mesh.cli.actions.ledger:command", **locals())
