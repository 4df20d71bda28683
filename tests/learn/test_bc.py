"""Behaviour cloning: data, training, held-out accuracy vs the majority predictor, model files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mesh.data import load_trials
from mesh.learn.bc import BCConfig, action_metrics, bc_dataset, fit_bc, majority_metrics
from mesh.learn.bc_library import train_bc_models
from mesh.policies.bc import BCPolicy

LAYOUT = "cramped_room"


@pytest.fixture(scope="module")
def splits():
    return load_trials(split="train", layouts=[LAYOUT]), load_trials(split="test", layouts=[LAYOUT])


def test_dataset_has_both_chefs(splits):
    train, _ = splits
    X, y = bc_dataset(train[:1], "keep")
    assert X.shape == (2 * train[0].n_steps, 96) and y.shape == (2 * train[0].n_steps,)
    Xd, yd = bc_dataset(train[:1], "drop")
    assert (yd != 4).all() and len(yd) == int((train[0].actions != 4).sum())


@pytest.mark.parametrize("stay_policy", ["drop", "keep"])
def test_bc_beats_majority_on_heldout(splits, stay_policy):
    train, test = splits
    X, y = bc_dataset(train, stay_policy)
    pol, info = fit_bc(X, y, BCConfig(max_epochs=2, stay_policy=stay_policy))
    assert info.epochs <= 2 and info.n_val == pytest.approx(0.15 * len(y), abs=1)
    Xt, yt = bc_dataset(test, stay_policy)  # held-out teams, scored on the steps the model was made for
    bc, maj = action_metrics(pol, Xt, yt), majority_metrics(y, yt)
    assert bc["nll"] < maj["nll"] - 0.1
    if stay_policy == "drop":
        assert bc["accuracy"] > maj["accuracy"] + 0.2


def test_policy_file_roundtrip_and_size(tmp_path, splits):
    X, y = bc_dataset(splits[0][:2])
    pol, _ = fit_bc(X, y, BCConfig(max_epochs=1))
    path = pol.save(tmp_path / "m.pt")
    assert path.stat().st_size < 200_000
    back = BCPolicy.load(path)
    np.testing.assert_allclose(back.probs(X[:50]), pol.probs(X[:50]), rtol=1e-6)
    assert back.config["hidden"] == [64, 64] or tuple(back.config["hidden"]) == (64, 64)
    p = pol.probs(X[:10])
    np.testing.assert_allclose(p.sum(1), 1.0, rtol=1e-6)


def test_train_bc_models_writes_library(tmp_path):
    cfg = BCConfig(max_epochs=1, eval_games=2)
    res = train_bc_models(LAYOUT, "train", cfg, out_root=tmp_path, names=("bc_all", "h_proxy"),
                          assignments={}, log=lambda *a: None)
    assert set(res) == {"bc_all", "h_proxy"}
    folder = tmp_path / "train" / LAYOUT
    man = json.loads((folder / "bc_all.json").read_text())
    for key in ("command", "seed", "git_commit", "metrics", "config", "created"):
        assert key in man
    assert man["config"]["stay_policy"] == cfg.stay_policy
    assert "bc_bc_soups" in man["metrics"] and "heldout" in man["metrics"]
    assert (folder / "h_proxy.pt").is_file()


def test_finetune_keeps_normalisation(splits):
    X, y = bc_dataset(splits[0][:2])
    base, _ = fit_bc(X, y, BCConfig(max_epochs=1))
    X2, y2 = bc_dataset(splits[0][2:3])
    tuned, info = fit_bc(X2, y2, BCConfig(finetune_max_epochs=1), init=base, finetune=True)
    np.testing.assert_array_equal(tuned.mean, base.mean)
    assert info.epochs == 1


def test_validation_mask_is_fixed_per_trial(splits):
    tr = splits[0][0]
    from mesh.learn.bc import validation_mask

    m = validation_mask(tr, 0.15, 0)
    np.testing.assert_array_equal(m, validation_mask(tr, 0.15, 0))
    assert abs(m.mean() - 0.15) < 0.03
    X, y, v = bc_dataset([tr], "drop", 0.15, 0)
    assert v.shape == y.shape and v.dtype == bool


def test_loading_an_agent_does_not_reach_the_harness():
    # agents.library -> learn.bc must not lead to evaluate.harness, which imports agents.library back
    code = ("import sys; import mesh.learn.bc; from mesh.agents.library import load; load('bc_all', 'cramped_room'); "
            "print(sorted(m for m in sys.modules if m.startswith('mesh.evaluate')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "[]"


def _mesh_imports(module: str) -> set[str]:
    """The mesh modules (and their packages) that ``module`` imports anywhere, functions included,
    leaving out its ``if __name__ == "__main__":`` block."""
    import ast
    import importlib.util

    def exists(name: str) -> bool:
        try:
            return importlib.util.find_spec(name) is not None
        except ModuleNotFoundError:
            return False

    found: set[str] = set()

    class Visitor(ast.NodeVisitor):
        def visit_If(self, node):
            test = node.test
            if not (isinstance(test, ast.Compare) and getattr(test.left, "id", None) == "__name__"):
                self.generic_visit(node)

        def visit_Import(self, node):
            found.update(a.name for a in node.names)

        def visit_ImportFrom(self, node):
            if node.module:
                found.add(node.module)
                found.update(f"{node.module}.{a.name}" for a in node.names)

    Visitor().visit(ast.parse(Path(importlib.util.find_spec(module).origin).read_text()))
    names = {n for n in found if n.startswith("mesh") and exists(n)}
    return names | {".".join(n.split(".")[:i]) for n in names for i in range(1, n.count(".") + 1)}


def test_bc_reaches_neither_the_harness_nor_the_agent_library():
    import importlib.util

    # no file circle either: bc.py runs nothing as a script (the `__main__` shim into bc_library is gone)
    assert "mesh.learn.bc_library" not in _mesh_imports("mesh.learn.bc")
    assert "__main__" not in Path(importlib.util.find_spec("mesh.learn.bc").origin).read_text()
    seen, todo = set(), ["mesh.learn.bc"]
    while todo:
        for name in _mesh_imports(todo.pop()) - seen:
            seen.add(name)
            todo.append(name)
    assert not {m for m in seen if m.startswith(("mesh.evaluate", "mesh.agents"))}, sorted(seen)
