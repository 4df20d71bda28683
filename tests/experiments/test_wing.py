"""The experiments wing's rules, read from the source: the library never imports it, and it reaches the
library only through public names and hooks (no underscore name, no write into a registry's internals)."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from mesh import experiments
from mesh.experiments import EXPERIMENTS

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src" / "mesh"
WING = SRC / "experiments"


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(module, imported names, line) of every import in ``path``, inside functions too."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.append((node.module, [a.name for a in node.names], node.lineno))
    return out


def test_the_library_never_imports_the_wing():
    bad = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).as_posix()
        if rel.startswith(("experiments/", "cli/")):
            continue
        for module, names, line in _imports(path):
            if module == "mesh.experiments" or module.startswith("mesh.experiments.") or \
                    (module == "mesh" and "experiments" in names):
                bad.append(f"src/mesh/{rel}:{line} imports {module}")
    assert not bad, "\n".join(bad)


def test_the_wing_uses_only_public_names_of_the_library():
    bad = []
    for path in sorted(WING.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        library = set()  # names bound to library modules or objects in this file
        for module, names, line in _imports(path):
            if module.startswith("mesh") and not module.startswith("mesh.experiments"):
                parts = module.split(".") + names
                if any(p.startswith("_") and not p.startswith("__") for p in parts):
                    bad.append(f"{path.relative_to(ROOT)}:{line} imports a private name from {module}")
                library.update(names or [module.split(".")[0]])
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
                root = node.value
                while isinstance(root, ast.Attribute):
                    root = root.value
                if isinstance(root, ast.Name) and root.id in library:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno} reaches {root.id}...{node.attr}")
    assert not bad, "\n".join(bad)


def test_the_check_above_sees_a_private_reach():
    # the rule would pass vacuously on a parser that missed the forms it looks for
    tree = ast.parse("from mesh.agents import registry\nregistry._FACTORIES['x'] = 1\n")
    reach = [n for n in ast.walk(tree) if isinstance(n, ast.Attribute) and n.attr.startswith("_")]
    assert reach and isinstance(reach[0].value, ast.Name) and reach[0].value.id == "registry"


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_every_experiment_follows_the_convention(name):
    module_name, line = EXPERIMENTS[name]
    module = experiments.experiment(name)
    assert module.__name__ == module_name
    assert module.__doc__.strip().splitlines()[0] == line  # what `mesh run --help` lists
    assert dataclasses.is_dataclass(module.Config) and callable(module.main)
    for f in dataclasses.fields(module.Config):
        assert f.metadata.get("help"), f"{name}: option --{f.name.replace('_', '-')} has no help"


def test_the_entry_points_name_modules_of_the_wing():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["entry-points"]
    targets = [*project["mesh.agents"].values(), *project["mesh.rewards"].values()]
    assert targets and all(t.startswith("mesh.experiments.") for t in targets)
    for target in targets:
        module, _, attribute = target.partition(":")
        obj = importlib.import_module(module)
        assert not attribute or callable(getattr(obj, attribute))


def test_a_fresh_process_finds_the_plugins_through_the_entry_points():
    """A worker that unpickles a ground-truth partner's job imports no experiment: the reward kind
    and the agents come from the installed entry points (reinstall after changing pyproject.toml)."""
    code = ("import sys\n"
            "from mesh.learn.shaping import RewardConfig, TrainingReward\n"
            "from mesh.agents.registry import agent_names\n"
            "assert 'mesh.experiments' not in sys.modules\n"
            "TrainingReward(RewardConfig(kind='hidden_utility', shaping_horizon=0.0, utility=[1.0] * 12, pots=[3]))\n"
            "print(' '.join(n for n in agent_names() if n.startswith('gt')))\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["gt", "gt-adapt", "gt-mesh", "gt-mesh-bayes", "gt_br", "gt_generalist"]
