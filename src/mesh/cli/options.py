"""Option checks shared by the commands: a value outside its choices is a usage error (exit 2)."""

from __future__ import annotations

from collections.abc import Callable

import typer


def choice(*allowed: str) -> Callable:
    """A typer option callback that accepts only ``allowed`` (each value of a repeatable option).

    Raising :class:`typer.BadParameter` makes a bad value a usage error: one line, status 2, with the
    option's name, before the command starts.
    """

    def check(value):
        values = value if isinstance(value, list | tuple) else [value]
        bad = [v for v in values if v is not None and v not in allowed]
        if bad:
            raise typer.BadParameter(f"'{bad[0]}' is not one of {', '.join(allowed)}.")
        return value

    return check
