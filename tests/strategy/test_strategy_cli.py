"""``mesh strategies fit/show``: the JSON contract, saved artefacts, and one-sentence errors."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mesh.cli import app
from mesh.strategy import load_assignments

EXAMPLE = Path(str(resources.files("mesh") / "data" / "examples" / "strategy_events.csv"))
FAST = ["--restarts", "2", "--stability-seeds", "2"]


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    out = tmp_path_factory.mktemp("strategies")
    result = CliRunner().invoke(
        app, ["strategies", "fit", "--all", "--input", str(EXAMPLE), "--out", str(out), "--json",
              "--representation", "occupancy", *FAST],
    )
    assert result.exit_code == 0, result.output
    return out, json.loads(result.stdout)


def test_example_file_ships_with_the_package():
    assert EXAMPLE.is_file()


def test_fit_json_contract(fitted):
    _, payload = fitted
    assert list(payload) == ["strategy_events"]
    entry = payload["strategy_events"]
    for key in ("n_hidden", "k", "silhouette", "sizes", "stability_ari", "grid"):
        assert key in entry
    assert sum(entry["sizes"]) == 12 and len(entry["sizes"]) == entry["k"]
    assert all(set(cell) == {"n_hidden", "k", "silhouette"} for cell in entry["grid"])
    assert {c["n_hidden"] for c in entry["grid"]} == {2, 3, 4, 5, 6}
    assert {"state_index", "onehot", "occupancy"} <= set(entry["representations"])


def test_example_styles_are_recovered(fitted):
    out, payload = fitted
    assert payload["strategy_events"]["k"] == 3
    groups = load_assignments("strategy_events", "all", root=out)
    by_style = [{groups[f"team{i:02d}"] for i in range(start, start + 4)} for start in (1, 5, 9)]
    assert all(len(s) == 1 for s in by_style) and len(set.union(*by_style)) == 3


def test_artefacts_written(fitted):
    out, _ = fitted
    saved = json.loads((out / "all" / "strategy_events.json").read_text())
    assert (out / "all" / "strategy_events_silhouette.png").stat().st_size > 1000
    for key in ("assignments", "seeds", "grid", "strategies", "alphabet", "hmm"):
        assert key in saved
    assert len(saved["seeds"]["stability_seeds"]) == 2
    assert saved["alphabet"]["players"] == ["A", "B"]


def test_show_prints_descriptions(fitted):
    out, _ = fitted
    result = CliRunner().invoke(app, ["strategies", "show", "strategy_events", "--dir", str(out), "--protocol", "all"])  # fit defaults to all
    assert result.exit_code == 0
    assert "Strategy 0:" in result.stdout and "chef A does" in result.stdout


def test_train_protocol_uses_train_split(tmp_path):
    result = CliRunner().invoke(
        app, ["strategies", "fit", "--all", "--input", str(EXAMPLE), "--out", str(tmp_path), "--json",
              "--protocol", "train", "--stability-seeds", "0", "--restarts", "1"],
    )
    assert result.exit_code == 0, result.output
    assert sum(json.loads(result.stdout)["strategy_events"]["sizes"]) == 9
    saved = json.loads((tmp_path / "train" / "strategy_events.json").read_text())
    held = {**saved["holdout_assignments"], **saved["holdout_skipped"]}
    assert sorted(held) == ["team04", "team08", "team12"]  # the test split, placed (or listed), not fitted


def test_bad_layout_choice_is_a_strategy_error(tmp_path):
    result = CliRunner().invoke(app, ["strategies", "fit", "--input", str(EXAMPLE), "--out", str(tmp_path)])
    assert result.exit_code == 2 and "--layout NAME or --all" in result.output  # usage errors, before loading
    unknown = CliRunner().invoke(app, ["strategies", "fit", "--layout", "moon_base", "--out", str(tmp_path)])
    assert unknown.exit_code == 2 and "unknown layout 'moon_base'" in unknown.output


def test_error_is_one_sentence_without_traceback(tmp_path):
    bad = tmp_path / "events.csv"
    bad.write_text("team,time,player,subtask\na,1,0,x\na,2,1,y\nb,1,0,x\n")
    proc = subprocess.run(
        [sys.executable, "-m", "mesh.cli", "strategies", "fit", "--all", "--input", str(bad), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("error: Team 'a' has only 2 subtask events")
