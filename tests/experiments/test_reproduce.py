"""The reproduce experiment: its options (one Config for `mesh reproduce` and `mesh run reproduce`),
the checks before any work, the sentences written from the numbers and the test-ledger line."""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import pandas as pd
import pytest

from mesh.experiments import ConfigError, command_line
from mesh.experiments.reproduce import Config
from mesh.experiments.reproduce.plan import AGENTS, Plan
from mesh.experiments.reproduce.report import held_out_use


def test_a_reproduce_run_lists_every_candidate_and_partner():
    agents, partners = held_out_use(Plan(layouts=["cramped_room"]), {"ground_truth": {"results": [
        {"means": [{"agent": "gt-adapt"}, {"agent": "baseline"}], "recogniser": {"agent": "baseline"}}]}})
    assert set(AGENTS) | {"mesh-bc", "gt-adapt"} <= set(agents) and len(agents) == len(set(agents))
    assert partners == ["h_population", "h_proxy", "gt:test"]
    assert held_out_use(Plan(layouts=["cramped_room"], protocol="all"), {})[1] == ["h_population", "h_all"]


def test_mesh_reproduce_takes_exactly_the_config_fields_with_their_defaults():
    from mesh.cli.reproduce import command

    flags = {"all_layouts": "all"}  # `--all`: the one parameter whose Python name differs
    params = {flags.get(n, n): p.default.default for n, p in inspect.signature(command).parameters.items()}
    fields = {f.name: f for f in dataclasses.fields(Config)}
    assert set(params) == set(fields)
    for name, f in fields.items():
        default = f.default_factory() if f.default is dataclasses.MISSING else f.default
        assert params[name] == default or (params[name] is None and default == []), name


def test_the_config_resolves_layouts_and_the_report_and_refuses_bad_values():
    c = Config(all=True, protocol="all", train_seeds=2, seeds=2)
    plan = c.plan()
    assert len(plan.layouts) == 5 and plan.out.as_posix() == "docs/results.md"  # its section of the one report
    assert plan.merge and plan.readme is not None and plan.readme.as_posix() == "README.md"
    assert not Config(layout=["cramped_room"], out=Path("r.md")).plan().merge  # --out: the whole report there
    assert plan.train_seeds == (0, 1) and plan.seeds == [0, 1] and plan.partner == "h_all"
    assert Config(layout=["cramped_room"]).plan().out.as_posix() == "docs/results.md"
    for bad, match in (({}, "at least one --layout"), ({"layout": ["nowhere"]}, "unknown layout"),
                       ({"all": True, "action_rule": "greedy"}, "action rule"),
                       ({"all": True, "train_seeds": 0}, "--train-seeds must be at least 1")):
        with pytest.raises(ConfigError, match=match):
            Config(**bad)


def test_the_recorded_command_names_every_option_that_is_not_the_default():
    c = Config(all=True, skip_train=True, population_games=5)
    assert command_line("reproduce", c) == "mesh run reproduce --all --population-games 5 --skip-train"


def test_report_sentences_name_wins_ties_and_losses():
    from mesh.experiments.reproduce.evaluations import _paired_sentences, _welch_sentences

    tab = pd.DataFrame([{"layout": "a", "agent_index": 0, "diff": -1.0, "ci_low": -1.5, "ci_high": -0.5, "p": 0.01},
                        {"layout": "a", "agent_index": 1, "diff": -0.1, "ci_low": -0.6, "ci_high": 0.4, "p": 0.6},
                        {"layout": "b", "agent_index": 0, "diff": 0.5, "ci_low": 0.1, "ci_high": 0.9, "p": 0.02}])
    text = _paired_sentences(tab, "MESH", "the baseline", "sample")[0]
    assert "in 1 of 3 cells: b (chef 1); it ties (CI across 0) in 1;" in text
    assert "significantly fewer in 1: a (chef 1)." in text
    assert "+0.50 soups per game in b (chef 1), the smallest -1.00 in a (chef 1)" in text
    welch = _welch_sentences(tab, "MESH", "argmax")[0]
    assert "in 1 of 3 cells (b (chef 1)), significantly fewer in 1 (a (chef 1)), and neither in 1." in welch


def test_reproduce_checks_the_library_before_any_work(tmp_path):
    from typer.testing import CliRunner

    from mesh.cli import app
    from mesh.errors import ArtifactError

    out = tmp_path / "r.md"
    res = CliRunner().invoke(app, ["reproduce", "--layout", "cramped_room", "--skip-train", "--train-seeds", "9",
                                   "--out", str(out), "--figures", str(tmp_path / "f")])
    assert isinstance(res.exception, ArtifactError) and "--ppo-seed 3" in str(res.exception)  # first missing
    assert not out.exists() and not (tmp_path / "f").exists()


def test_the_experiment_checks_the_library_the_same_way(tmp_path):
    from mesh.errors import ArtifactError
    from mesh.experiments.reproduce import main

    out = tmp_path / "r.md"
    with pytest.raises(ArtifactError, match="--ppo-seed 3"):
        main(Config(layout=["cramped_room"], skip_train=True, train_seeds=9, out=out, figures=tmp_path / "f"))
    assert not out.exists() and not (tmp_path / "f").exists()
