"""``mesh run``: the experiments listed without importing one, options made from each experiment's
``Config``, usage errors in one line with status 2, and one small real run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mesh.cli import main
from mesh.experiments import EXPERIMENTS, command_line
from mesh.experiments.ground_truth import why

ROOT = Path(__file__).resolve().parents[2]


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as done:
        main(argv)
    out = capsys.readouterr()
    return done.value.code, out.out, out.err


def test_the_help_lists_every_experiment_and_imports_none():
    code = ("import sys\nfrom mesh.cli import main\ntry:\n    main(['run', '--help'])\nexcept SystemExit:\n    pass\n"
            "print('LOADED', sorted(m for m in sys.modules if m.startswith('mesh.experiments.') or m == 'torch'))\n")
    # mesh.experiments.reproduce: the light Config module of `mesh reproduce`, which every `mesh` loads
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]),
           "COLUMNS": "200"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    for name, (_, line) in EXPERIMENTS.items():
        assert f"{name} " in res.stdout and line in " ".join(res.stdout.split())
    assert "LOADED ['mesh.experiments.reproduce']" in res.stdout


def test_an_experiments_help_lists_its_config_fields(capsys):
    code, out, _ = _run(["run", "ground-truth-why", "--help"], capsys)
    assert code == 0
    for option in ("--layout", "--games", "--teammate", "--crossplay-split", "--no-noise-floor", "--json"):
        assert option in out
    assert "games per partner per seat" in " ".join(out.replace("│", " ").split())  # the field's help


def test_an_unknown_experiment_is_one_line_and_status_2(capsys):
    code, out, err = _run(["run", "no-such-experiment"], capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("error: ") and "no-such-experiment" in err


@pytest.mark.parametrize("argv", [
    ["run", "ground-truth-why", "--layout", "cramped_room", "--games", "many"],  # not an int
    ["run", "ground-truth", "--layout", "cramped_room", "--out", "x", "--per-class", "4"],  # the Config refuses it
    ["run", "popgen", "--layout", "cramped_room", "--out", "x", "--response-config", "total_steps=5"],
    ["run", "ground-truth-why", "--games", "1"],  # a required option missing
])
def test_a_bad_value_is_one_line_and_status_2(argv, capsys):
    code, out, err = _run(argv, capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err


def test_the_recorded_command_names_every_option_not_at_its_default(tmp_path):
    config = why.Config(layout="cramped_room", teammate=["baseline", "gt_generalist"], noise_floor=False,
                        json=tmp_path / "w.json")
    assert command_line("ground-truth-why", config) == (
        f"mesh run ground-truth-why --layout cramped_room --teammate baseline --teammate gt_generalist "
        f"--no-noise-floor --json {tmp_path}/w.json")


def test_a_small_real_run(tmp_path, capsys):
    """The diagnostics on the training partners (the test split untouched), two games per partner and seat (five per class for the five-fold accuracy)."""
    out = tmp_path / "why.json"
    code, stdout, _ = _run(["run", "ground-truth-why", "--layout", "cramped_room", "--games", "2", "--split", "train",
                            "--crossplay-split", "validation", "--teammate", "baseline", "--no-noise-floor",
                            "--json", str(out)], capsys)
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["layout"] == "cramped_room" and doc["split"] == "train" and doc["games_per_partner_per_seat"] == 2
    assert list(doc["teammates"]) == ["baseline"] and list(doc["crossplay"]) == ["validation"]
    assert "baseline: recogniser ARI" in stdout and "crossplay validation:" in stdout
