"""The select-adaptive experiment: its options, the report of a saved run, and the choice files it writes."""

from __future__ import annotations

import json

import pytest

from mesh.experiments import ConfigError, command_line
from mesh.experiments.select_adaptive import Config, main, report, write_choice
from mesh.paths import repo_root
from mesh.policies import artifacts

SAVED = repo_root() / "benchmarks" / "results" / "select_adaptive.json"


def test_bad_options_are_config_errors():
    with pytest.raises(ConfigError, match="unknown layout 'nowhere'"):
        Config(layout=["nowhere"])
    with pytest.raises(ConfigError, match="unknown generalist"):
        Config(generalist=["mesh"])
    with pytest.raises(ConfigError, match="--games"):
        Config(games=0)


def test_the_saved_run_reports_the_shipped_choices(capsys):
    assert main(Config(report=SAVED)) == 0
    text = capsys.readouterr().out
    chosen = [r for r in text.splitlines() if r.startswith("| forced_coordination | popgen | static |")]
    assert chosen and "[0, 0, 0, 0]; [1, 1, 1, 1]" in chosen[-1]
    assert text == report(json.loads(SAVED.read_text())) + "\n"


def test_the_choice_written_from_the_saved_run_is_the_shipped_one(tmp_path):
    command = command_line("select-adaptive", Config(games=10, write=tmp_path))
    assert command == f"mesh run select-adaptive --write {tmp_path}"  # 10 games is the default
    for result in json.loads(SAVED.read_text()):
        path = write_choice(result, tmp_path, command)
        written = json.loads(path.read_text())
        shipped = artifacts.read_manifest(artifacts.pretrained_root() / "train" / result["layout"] / "adaptive.json")
        assert written["choice"] == shipped["choice"] and written["command"] == command
        assert shipped["command"].startswith("mesh run select-adaptive ")  # the recorded command runs today
