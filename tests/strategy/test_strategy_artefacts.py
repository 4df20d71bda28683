"""Saved results: round trip, missing files, and the committed 2019 results."""

from __future__ import annotations

import pytest

from mesh.errors import ArtifactError
from mesh.strategy import StrategyError, load_assignments
from mesh.strategy.artefacts import committed_results_dir, load_result, write_result
from mesh.strategy.batch import STUDY_LAYOUTS


def test_round_trip(tmp_path):
    write_result(tmp_path, {"layout": "x", "protocol": "train", "assignments": {"t1": 0, "t2": 1}})
    assert load_assignments("x", "train", root=tmp_path) == {"t1": 0, "t2": 1}


def test_missing_result_names_the_command(tmp_path):
    with pytest.raises(ArtifactError, match="mesh strategies fit --layout nowhere --protocol all"):
        load_result("nowhere", "all", root=tmp_path)


def test_unknown_protocol(tmp_path):
    with pytest.raises(StrategyError, match="Unknown data protocol 'test'"):
        load_result("x", "test", root=tmp_path)


@pytest.mark.parametrize("protocol", ["all", "train"])
@pytest.mark.parametrize("layout", STUDY_LAYOUTS)
def test_committed_results_give_team_strategy_maps(layout, protocol):
    result = load_result(layout, protocol, committed_results_dir())
    groups = load_assignments(layout, protocol)
    assert len(groups) == result["n_teams"] and set(groups.values()) == set(range(result["k"]))
    assert all(("train" in team) for team in groups) or protocol == "all"
    if protocol == "train":  # test teams are placed, not fitted on
        with_test = load_assignments(layout, protocol, include_holdout=True)
        assert set(with_test) - set(groups) == set(result["holdout_assignments"])
        assert all("test" in team for team in result["holdout_assignments"])
    assert (committed_results_dir() / protocol / f"{layout}_silhouette.png").is_file()
