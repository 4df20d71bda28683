"""The experiments that print reports from saved numbers or files: paired tables, the library's tables,
the strategy tables, the manifest rekeying, and the BC and IRL runs outside the pipeline."""

from __future__ import annotations

import json

import pytest

from mesh.errors import MeshError
from mesh.evaluate.paired import markdown, paired_rows
from mesh.experiments import ConfigError, command_line
from mesh.policies import artifacts


def _evaluation(agent, means):
    return [{"layout": "cramped_room", "agent_index": 0, "agent": agent, "games_per_partner": 20,
             "train_seeds": [0, 1, 2],
             "per_partner": [{"member": f"t-{i}:0", "soups_mean": m} for i, m in enumerate(means)]}]


def test_paired_prints_the_table_and_writes_the_rows(tmp_path, capsys):
    from mesh.experiments.paired import Config, main

    a, b = _evaluation("new", [10.0, 9.0, 8.0, 7.5]), _evaluation("baseline", [9.0, 8.2, 7.1, 6.4])
    (tmp_path / "a.json").write_text(json.dumps(a))
    (tmp_path / "b.json").write_text(json.dumps(b))
    assert main(Config(a=tmp_path / "a.json", b=tmp_path / "b.json", json=tmp_path / "rows.json")) == 0
    rows = paired_rows(a, b)
    assert capsys.readouterr().out == markdown(rows) + "\n" and "new versus baseline: wins 1" in markdown(rows)
    assert json.loads((tmp_path / "rows.json").read_text()) == rows
    (tmp_path / "bad.json").write_text("not json")
    with pytest.raises(MeshError, match="is not the JSON output of `mesh evaluate --json`"):
        main(Config(a=tmp_path / "bad.json", b=tmp_path / "b.json"))


def test_library_report_prints_the_four_tables_of_the_shipped_library(capsys):
    from mesh.experiments.library_report import Config, main

    assert main(Config()) == 0
    out = capsys.readouterr().out
    titles = [line for line in out.splitlines() if line.startswith("### ")]
    assert titles == ["### Held-out action prediction", "### BC+BC soups per 400 steps", "### IRL θ_k (unit norm)",
                      "### PPO policies"]
    assert "| cramped_room |" in out


def test_the_committed_library_report_is_what_the_shipped_manifests_give(tmp_path):
    from mesh.experiments.library_report import Config, main, report
    from mesh.paths import repo_root
    from mesh.policies import artifacts

    assert main(Config(md=tmp_path / "lib.md")) == 0
    text = (tmp_path / "lib.md").read_text(encoding="utf-8")
    assert text == report(artifacts.pretrained_root()) and "### PPO policies" in text
    root = repo_root()
    if root is not None:  # benchmarks/results/library_report.md, written by `mesh run library-report --md`
        assert (root / "benchmarks" / "results" / "library_report.md").read_text(encoding="utf-8") == text


def test_strategy_report_prints_each_protocols_table(capsys):
    from mesh.experiments.strategy_report import Config, main, results_table
    from mesh.strategy.artefacts import committed_results_dir

    assert main(Config()) == 0
    out = capsys.readouterr().out
    assert "### protocol `train`" in out and results_table(committed_results_dir(), "train") in out


def test_rekey_library_finds_every_shipped_key_current(capsys):
    from mesh.experiments.rekey_library import Config, main

    with pytest.raises(ConfigError, match="unknown protocol"):
        Config(protocol=["nowhere"])
    assert main(Config(protocol=["train"], ppo_seed=[0], dry_run=True)) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines and all(line.endswith(": current") for line in lines), lines


def test_bc_models_and_irl_rewards_check_their_options_and_record_their_command(tmp_path):
    from mesh.experiments import bc_models, irl_rewards

    for module in (bc_models, irl_rewards):
        with pytest.raises(ConfigError, match="at least one --layout"):
            module.Config(layout=[])
        with pytest.raises(ConfigError, match="unknown protocol"):
            module.Config(layout=["cramped_room"], protocol="test")
    with pytest.raises(ConfigError, match="stay policy"):
        bc_models.Config(layout=["cramped_room"], stay_policy="sometimes")
    config = bc_models.Config(layout=["cramped_room"], name=["h_proxy"], games=0, out=tmp_path)
    assert bc_models.main(config) == 0
    manifest = artifacts.read_manifest(tmp_path / "train" / "cramped_room" / "h_proxy.json")
    assert manifest["command"] == command_line("bc-models", config)
    assert manifest["command"] == f"mesh run bc-models --layout cramped_room --games 0 --name h_proxy --out {tmp_path}"
    assert sorted(p.name for p in (tmp_path / "train" / "cramped_room").iterdir()) == ["h_proxy.json", "h_proxy.pt"]


def test_the_committed_strategy_descriptions_are_what_the_committed_results_give(tmp_path):
    from mesh.experiments.strategy_report import Config, description_files, main
    from mesh.paths import repo_root
    from mesh.strategy.artefacts import committed_results_dir

    files = description_files(committed_results_dir())
    assert len(files) == 11 and files["all/cramped_room.txt"].startswith("cramped_room (all teams, state_index)")
    assert "### protocol `train`" in files["results.md"] and "| cramped_room | 8 | 105 | 2 | 2 | 0.674 |" in files["results.md"]
    assert main(Config(describe_out=tmp_path / "tables")) == 0
    assert [p.name for p in (tmp_path / "tables").iterdir()] == ["results.md"]  # the tables only
    assert main(Config(describe_out=tmp_path, describe=True)) == 0
    assert (tmp_path / "train" / "counter_circuit.txt").read_text() == files["train/counter_circuit.txt"]
    root = repo_root()
    if root is not None:  # docs/figures/strategies/results.md, written by `mesh run strategy-report --describe-out`
        committed = root / "docs" / "figures" / "strategies" / "results.md"
        assert committed.read_text(encoding="utf-8") == files["results.md"]
