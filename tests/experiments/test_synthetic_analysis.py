"""The synthetic-analysis experiment: the whole analysis of a paper-like synthetic study, no database."""

from __future__ import annotations

import json
import math

import pytest

from mesh.errors import MeshError
from mesh.experiments import ConfigError
from mesh.experiments.synthetic_analysis import Config, main


def test_it_prints_the_result_as_json(tmp_path, capsys):
    assert main(Config(synthetic=30, out=tmp_path, json=True, no_figures=True)) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["n_participants"] == 30 + 2 and r["exclusions"] == {
        "incomplete": 2,
        "low_key_presses": 2,
        "out_of_design": 0,
        "key_press_outlier": 1,
    }
    assert math.isfinite(r["anova"]["soups"][1]["F"])
    assert (tmp_path / "report.md").is_file()


def test_a_bad_option_is_a_config_error_and_a_study_too_small_one_sentence(tmp_path):
    with pytest.raises(ConfigError, match="alpha"):
        Config(synthetic=10, out=tmp_path, alpha=2.0)
    with pytest.raises(ConfigError):
        Config(synthetic=10, out=tmp_path, gg="sometimes")
    with pytest.raises(MeshError) as err:
        main(Config(synthetic=1, out=tmp_path))
    assert not isinstance(err.value, ConfigError) and str(err.value).count("\n") == 0
