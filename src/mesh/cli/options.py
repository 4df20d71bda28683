"""Option checks shared by the commands: a value outside its choices, or a layout that does not exist, is a
usage error (exit 2), found before the command loads anything heavy."""

from __future__ import annotations

from collections.abc import Callable

import typer

from mesh.layout_names import imported_layout_names, layout_names, unknown_layout_message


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


def layout(trainable: bool = False) -> Callable:
    """A typer option callback that refuses a layout the command cannot find (each value of a repeatable
    option), from the layout files alone: any name :func:`mesh.env.layout.load_layout` takes, or with
    ``trainable`` only the shipped and imported layouts, as ``mesh train`` plans them."""

    def check(value):
        values = value if isinstance(value, list | tuple) else [value]
        for name in (v for v in values if v is not None):
            if trainable:
                known = set(layout_names()) | set(imported_layout_names())
                message = None if name in known else f"unknown layout '{name}'; known layouts: {', '.join(sorted(known))}."
            else:
                message = unknown_layout_message(name)
            if message:
                raise typer.BadParameter(message)
        return value

    return check
