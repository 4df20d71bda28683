"""``mesh run NAME [options]``: one experiment of the wing (:mod:`mesh.experiments`), its options made
from its ``Config`` dataclass.

``mesh run --help`` lists :data:`mesh.experiments.EXPERIMENTS` and imports no experiment; ``mesh
run NAME`` imports that experiment's module, turns every field of its ``Config`` into a typer option
(the convention is in the :mod:`mesh.experiments` docstring) and calls ``main(Config(...))``. A
:class:`mesh.experiments.ConfigError` from the config is a usage error (one line, status 2).
"""

from __future__ import annotations

import dataclasses
import inspect
import typing
from types import ModuleType
from typing import Any

import typer

from mesh.cli.groups import TableGroup
from mesh.cli.options import choice
from mesh.cli.outputs import check_output
from mesh.cli.progress import progress
from mesh.experiments import EXPERIMENTS, ConfigError, experiment

_click = typer.core._click  # the click that typer >= 0.29 ships and builds its commands with


def _parameter(f: dataclasses.Field, annotation: Any) -> inspect.Parameter:
    """One option of ``mesh run NAME``: ``--field-name``, its type, default and help from the field."""
    flag = "--" + f.name.replace("_", "-")
    if f.default is not dataclasses.MISSING:
        default = f.default
    elif f.default_factory is not dataclasses.MISSING:
        default = f.default_factory()
    else:
        default = ...  # required
    if annotation is bool:
        names = [flag] if default is False else [f"{flag}/--no-{flag[2:]}"]
    else:
        names = [flag]
    if isinstance(default, list) and not default:
        default = None  # typer's repeatable option with nothing given: the field's own empty default
    annotation, allowed = _choices(annotation)
    option = typer.Option(default, *names, help=f.metadata.get("help"), show_default=default not in (None, ...),
                          callback=choice(*allowed) if allowed else None)
    return inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=option, annotation=annotation)


def _choices(annotation: Any) -> tuple[Any, tuple[str, ...]]:
    """A ``Literal[...]`` (or ``list[Literal[...]]``) field as ``str`` (``list[str]``) with its allowed
    values, checked by the same callback as every other command's choices (one line, status 2)."""
    if typing.get_origin(annotation) is typing.Literal:
        return str, typing.get_args(annotation)
    if typing.get_origin(annotation) is list:
        (inner,) = typing.get_args(annotation)
        if typing.get_origin(inner) is typing.Literal:
            return list[str], typing.get_args(inner)
    return annotation, ()


def _command(name: str, module: ModuleType) -> Any:
    """The typer command function of experiment ``name``: its signature made from ``module.Config``."""
    config_class = module.Config
    hints = typing.get_type_hints(config_class)
    config_fields = dataclasses.fields(config_class)

    def run(**values: Any) -> None:
        given = {k: (list(v) if isinstance(v, list | tuple) and typing.get_origin(hints[k]) is list else v)
                 for k, v in values.items() if not (v is None and _has_default(k, config_fields))}
        try:
            config = config_class(**given)
        except ConfigError as exc:
            raise _click.exceptions.UsageError(str(exc)) from None
        for f in config_fields:  # paths the run writes: refused now, not after minutes of work
            if f.metadata.get("output"):
                check_output(getattr(config, f.name), "--" + f.name.replace("_", "-"), kind=f.metadata["output"])
        # an experiment whose main takes `progress` shows its waits with the command line's bars
        takes_progress = "progress" in inspect.signature(module.main).parameters
        code = module.main(config, progress=progress) if takes_progress else module.main(config)
        if code:
            raise typer.Exit(code)

    run.__signature__ = inspect.Signature([_parameter(f, hints[f.name]) for f in config_fields])
    run.__doc__ = "\n\n".join(" ".join(p.split()) for p in (module.__doc__ or "").strip().split("\n\n"))
    run.__name__ = name.replace("-", "_")
    return run


def experiment_command(name: str) -> Any:
    """The command of experiment ``name`` (its module imported now), for a command of its own name
    beside ``mesh run`` (``mesh reproduce``)."""
    return _command(name, experiment(name))


def _has_default(name: str, config_fields: tuple[dataclasses.Field, ...]) -> bool:
    f = next(f for f in config_fields if f.name == name)
    return f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING


class ExperimentGroup(TableGroup):
    """``mesh run``'s commands: the experiments of :data:`EXPERIMENTS`, each imported when it runs or
    shows its own help (the group's help lists the table's lines)."""

    kind = "experiment"

    def table(self) -> dict[str, str]:
        return {name: line for name, (_, line) in EXPERIMENTS.items()}

    def build(self, name: str) -> _click.Command:
        outer = typer.Typer(add_completion=False)
        outer.command(name=name)(_command(name, experiment(name)))

        @outer.callback()
        def _group() -> None:  # a callback makes `outer` a group even with one command
            """Holds the one command."""

        return typer.main.get_command(outer).commands[name]


app = typer.Typer(
    name="run",
    help="Run an experiment of the paper or the project: mesh run NAME [options] (mesh run NAME --help).",
    no_args_is_help=True,
    add_completion=False,
    cls=ExperimentGroup,
)

__all__ = ["ExperimentGroup", "app", "experiment_command"]
