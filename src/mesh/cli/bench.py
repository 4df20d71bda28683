"""``mesh bench NAME [options]``: run the benchmark ``benchmarks/NAME.py`` of the checkout.

Benchmarks are not part of the installed package: each is one module of the repository's
``benchmarks/`` folder with a docstring and a function ``main`` whose parameters are typer options.
``mesh bench --help`` lists them by the first line of their docstrings, read with ``ast`` (nothing
imported); ``mesh bench NAME ...`` loads ``benchmarks/NAME.py`` by its path and runs its ``main`` as
a typer command with the remaining arguments, so each benchmark's options are written once, in its
own file.
"""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import typer

from mesh.cli.groups import TableGroup
from mesh.errors import MeshError
from mesh.paths import repo_root

_click = typer.core._click  # the click that typer >= 0.29 ships and builds its commands with
PACKAGE = "benchmarks"  # the name the folder's modules are loaded under (they import each other by it)


def benchmarks_dir() -> Path:
    """The ``benchmarks/`` folder of the checkout this package runs from; a user error without one."""
    root = repo_root()
    if root is None or not (root / PACKAGE).is_dir():
        raise MeshError("benchmarks run from a checkout of the repository: clone it, `pip install -e .` there "
                        "and run `mesh bench` from that install.")
    return root / PACKAGE


def _is_benchmark(tree: ast.Module) -> bool:
    """A module of the convention: a top-level ``main`` (its parameters are the command's options; typer
    turns each default into one) and no ``if __name__ == "__main__"`` (a script of its own is not one)."""
    has_main = any(isinstance(n, ast.FunctionDef) and n.name == "main" for n in tree.body)
    guard = any(isinstance(n, ast.If) and isinstance(n.test, ast.Compare)
                and getattr(n.test.left, "id", None) == "__name__" for n in tree.body)
    return has_main and not guard


def available() -> dict[str, str]:
    """Benchmark name -> first line of its docstring, for every ``benchmarks/*.py`` of the convention."""
    found = {}
    for path in sorted(benchmarks_dir().glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        if _is_benchmark(tree):
            doc = (ast.get_docstring(tree) or "").strip()
            found[path.stem] = doc.splitlines()[0] if doc else ""
    return found


def load_benchmark(name: str) -> ModuleType:
    """The module ``benchmarks/NAME.py``, loaded by its path as ``benchmarks.NAME``.

    The folder itself becomes the package ``benchmarks`` (no ``__init__.py`` needed), so that a
    benchmark can import its neighbours, e.g. ``from benchmarks.references.runners import ...``.
    """
    folder = benchmarks_dir()
    path = folder / f"{name}.py"
    if not path.is_file():
        raise MeshError(f"no benchmark {name!r} in {folder}.")
    package = sys.modules.get(PACKAGE)
    if package is None or Path(list(getattr(package, "__path__", [""]))[0]).resolve() != folder.resolve():
        spec = importlib.util.spec_from_file_location(PACKAGE, folder / "__init__.py",
                                                      submodule_search_locations=[str(folder)])
        package = importlib.util.module_from_spec(spec)
        sys.modules[PACKAGE] = package
    full = f"{PACKAGE}.{name}"
    if full in sys.modules:
        return sys.modules[full]
    spec = importlib.util.spec_from_file_location(full, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[full] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(full, None)
        raise
    return module


def _command(name: str) -> _click.Command:
    """The click command of ``benchmarks/NAME.py``'s ``main``, named NAME."""
    module = load_benchmark(name)
    if not callable(getattr(module, "main", None)):
        raise MeshError(f"benchmarks/{name}.py has no function main.")
    holder = typer.Typer(add_completion=False)
    holder.command(name=name)(module.main)
    command = typer.main.get_command(holder)  # one command and no callback: the command itself
    command.name = name
    return command


class BenchGroup(TableGroup):
    """The benchmarks of ``benchmarks/`` as commands: listed from their docstrings, loaded when run."""

    kind = "benchmark"

    def table(self) -> dict[str, str]:
        try:
            return available()
        except MeshError:  # no checkout: nothing to list (running one says why, in one sentence)
            return {}

    def build(self, name: str) -> _click.Command:
        return _command(name)

    def resolve_command(self, ctx: _click.Context, args: list[str]) -> tuple[str | None, _click.Command | None,
                                                                            list[str]]:
        available()  # a MeshError (exit 1) without a checkout, before the usage error
        return super().resolve_command(ctx, args)

    def format_help(self, ctx: _click.Context, formatter: _click.HelpFormatter) -> None:
        super().format_help(ctx, formatter)
        if repo_root() is None:
            formatter.write_paragraph()
            formatter.write_text("No benchmarks here: benchmarks run from a checkout of the repository.")


app = typer.Typer(cls=BenchGroup, no_args_is_help=True,
                  help="Benchmarks of the checkout's benchmarks/ folder, printed as side-by-side ratios.")


@app.callback()
def _group() -> None:
    """Benchmarks of the checkout's benchmarks/ folder (``mesh bench NAME --help``: its options)."""
