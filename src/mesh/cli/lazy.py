"""Deferred work for the commands still written in two halves (``mesh bench``, ``mesh reproduce``): their
typer signature calls :func:`call`, which imports the work from :mod:`mesh.cli.actions` when the command
runs. Every other command imports its work inside its own body; this module goes once those two do too.
"""

from __future__ import annotations

import importlib
from typing import Any

from typer._click.globals import get_current_context  # typer >= 0.29's own click

from mesh.cli.progress import loading, quiet_for


def call(target: str, **params: Any) -> Any:
    """Run a command's work: the function ``"package.module:function"`` names, called with the command's
    parameters, its module imported now, behind the ``loading mesh <command>`` spinner."""
    ctx = get_current_context(silent=True)
    quiet = quiet_for(bool(params.get("as_json"))) or params.get("progress") is False
    module, _, attribute = target.partition(":")
    with loading(ctx.command_path if ctx is not None else target, quiet=quiet):
        work = getattr(importlib.import_module(module), attribute)
    return work(**params)
