"""The house's import rules, read from the source with ``ast`` (module-level and function-local imports).

* no import cycle between the modules of ``src/mesh``;
* no module imports from a floor above its own (the floors are listed, lowest first, in the
  "Floors" section of docs/ARCHITECTURE.md);
* imports inside functions only for the optional heavy dependencies and in the command line's
  bodies (``mesh.cli``: ``--help`` imports none of the floors below it), each line saying why;
* every module under ``src/mesh`` is named in docs/ARCHITECTURE.md.
"""

from __future__ import annotations

import ast
import graphlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
ARCHITECTURE = ROOT / "docs" / "ARCHITECTURE.md"

# Third-party packages that may be imported inside a function: optional extras or heavy programs
# that most runs never touch (ray: the parallel trainer; playwright: browser checks; overcooked_ai_py
# and jax/jaxmarl: the reference simulators, run only by the benchmarks and the compatibility check;
# tensorboard: optional learning-curve logging).
OPTIONAL = ("ray", "playwright", "overcooked_ai_py", "jax", "jaxmarl", "tensorboard")
# Packages whose functions may import anything: a command's body imports its work when it runs, so that
# `mesh --help` and `mesh <command> --help` load no torch, numba or SQLAlchemy (tests/cli/test_help_imports.py);
# likewise the Config module of `mesh reproduce`, a command of its own.
LOCAL_IMPORTS_ANYWHERE = ("mesh.cli", "mesh.experiments.reproduce")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted((SRC / "mesh").rglob("*.py"))}


def _is_main_guard(node: ast.AST) -> bool:
    t = getattr(node, "test", None)
    return isinstance(node, ast.If) and isinstance(t, ast.Compare) and getattr(t.left, "id", None) == "__name__"


def imports(module: str) -> list[tuple[str, int, bool]]:
    """(imported name, line, inside a function) for every import of ``module``, ``if __name__ ==
    "__main__":`` blocks left out (they run only as a script, never on import)."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: list[tuple[str, int, bool]] = []

    def visit(node: ast.AST, local: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if _is_main_guard(child):
                continue
            inner = local or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
            if isinstance(child, ast.Import):
                found.extend((a.name, child.lineno, local) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - child.level + 1]
                    source = ".".join(base + ([child.module] if child.module else []))
                else:
                    source = child.module or ""
                for a in child.names:  # `from pkg import module` imports the module
                    full = f"{source}.{a.name}"
                    found.append((full if full in MODULES else source, child.lineno, local))
            visit(child, inner)

    visit(ast.parse(path.read_text(encoding="utf-8")), False)
    return found


def mesh_target(name: str) -> str | None:
    """The module of ``src/mesh`` that importing ``name`` loads (None for third-party names)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


GRAPH = {m: {t for n, _, _ in imports(m) if (t := mesh_target(n)) and t != m} for m in MODULES}


def floors() -> list[list[str]]:
    """The floors of docs/ARCHITECTURE.md, lowest first: each a list of packages or modules."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    section = text.split("## Floors", 1)[1].split("\n## ", 1)[0]
    rows = [re.match(r"^\s*(\d+)\s{2,}(mesh[\w.]*(?:,\s*mesh[\w.]*)*)\s*(?:\s{2}.*)?$", line)
            for line in section.splitlines()]
    table = sorted((int(m.group(1)), [p.strip() for p in m.group(2).split(",")]) for m in rows if m)
    assert [n for n, _ in table] == list(range(len(table))), "floors must be numbered 0, 1, 2, ..."
    return [packages for _, packages in table]


def floor_of(module: str, table: list[list[str]]) -> int:
    """The floor of the longest listed prefix of ``module``."""
    best, length = None, -1
    for i, packages in enumerate(table):
        for p in packages:
            if (module == p or module.startswith(p + ".")) and len(p) > length:
                best, length = i, len(p)
    assert best is not None, f"{module} is on no floor of docs/ARCHITECTURE.md"
    return best


def test_no_import_cycle():
    try:
        tuple(graphlib.TopologicalSorter(GRAPH).static_order())
    except graphlib.CycleError as exc:
        pytest.fail(f"import cycle: {' -> '.join(exc.args[1])}")


def test_the_floors_only_look_down():
    table = floors()
    assert len(table) >= 8 and table[0][0] == "mesh"
    upward = sorted(f"{m} (floor {floor_of(m, table)}) imports {t} (floor {floor_of(t, table)})"
                    for m, targets in GRAPH.items() for t in targets if floor_of(t, table) > floor_of(m, table))
    assert not upward, "\n".join(upward)


def wings() -> dict[str, list[str]]:
    """The wings of docs/ARCHITECTURE.md: name -> its packages."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    section = text.split("## Wings", 1)[1].split("\n## ", 1)[0]
    rows = [re.match(r"^(\w+)\s{2,}(mesh[\w.]*(?:,\s*mesh[\w.]*)*)\s*$", line) for line in section.splitlines()]
    return {m.group(1): [p.strip() for p in m.group(2).split(",")] for m in rows if m}


def _wing_of(module: str, table: dict[str, list[str]]) -> str | None:
    return next((w for w, packages in table.items()
                 if any(module == p or module.startswith(p + ".") for p in packages)), None)


def test_the_wings_never_import_each_other():
    """The house's one rule beside the floors: learn/evaluate and study/analysis stand side by side on
    the ground, and neither wing imports the other (docs/ARCHITECTURE.md, "Two wings on one ground")."""
    table = wings()
    assert sorted(table) == ["study", "training"]
    assert {p for packages in table.values() for p in packages} == {
        "mesh.learn", "mesh.evaluate", "mesh.study", "mesh.analysis"}
    across = sorted(f"{m} ({_wing_of(m, table)} wing) imports {t} ({_wing_of(t, table)} wing)"
                    for m, targets in GRAPH.items() for t in targets
                    if _wing_of(m, table) and _wing_of(t, table) and _wing_of(m, table) != _wing_of(t, table))
    assert not across, "\n".join(across)


def test_the_wing_rule_can_fail():
    # the check above would pass vacuously on a graph or table that saw no wing at all
    table = wings()
    assert _wing_of("mesh.learn.ppo", table) == "training" and _wing_of("mesh.study.server", table) == "study"
    assert _wing_of("mesh.agents.moe", table) is None and _wing_of("mesh.experiments.reproduce", table) is None
    assert any(_wing_of(t, table) == "training" for t in GRAPH["mesh.experiments.reproduce.evaluations"])


def _imports_anything(module: str) -> bool:
    return any(module == p or (module.startswith(p + ".") and p == "mesh.cli") for p in LOCAL_IMPORTS_ANYWHERE)


def test_function_local_imports_only_for_optional_dependencies_or_the_cli_with_a_reason():
    bad = []
    for m, path in MODULES.items():
        lines = path.read_text(encoding="utf-8").splitlines()
        for name, line, local in imports(m):
            if not local:
                continue
            text = lines[line - 1]
            reason = re.search(r"#\s*noqa:[\w, ]*PLC0415\s+\S.{3,}", text)
            if (name.split(".")[0] not in OPTIONAL and not _imports_anything(m)) or not reason:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {text.strip()}")
    assert not bad, "function-local imports:\n" + "\n".join(bad)


def test_the_graph_sees_both_kinds_of_import():
    # the checks above would pass vacuously on a parser that missed imports
    assert "mesh.env.engine" in GRAPH["mesh.rollouts.play"]
    assert any(local for _, _, local in imports("mesh.learn.executors"))  # ray, inside a function
    assert ("mesh.learn.pipeline", True) in {(n, local) for n, _, local in imports("mesh.cli.train")}  # a body's
    assert not _imports_anything("mesh.learn") and not _imports_anything("mesh.client")
    assert not _imports_anything("mesh.experiments.reproduce.report")


def test_every_module_is_named_in_the_architecture_doc():
    text = ARCHITECTURE.read_text(encoding="utf-8")
    missing = [m for m in MODULES if m.count(".") and not re.search(rf"`{re.escape(m)}`", text)]
    assert not missing, "modules not listed in docs/ARCHITECTURE.md: " + ", ".join(missing)
