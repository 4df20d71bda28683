"""``mesh evaluate --library DIR`` plays the agents of DIR before the shipped library's; the folder is an
argument handed down to every load, not a setting left behind."""

from __future__ import annotations

import pytest

from mesh.agents.library import load
from mesh.cli import main
from mesh.errors import ArtifactError
from mesh.policies.artifacts import artifact_path, output_root, save_model


def test_evaluate_reads_the_library_folder_first(tmp_path, monkeypatch, capsys):
    default = output_root()
    folder = tmp_path / "train" / "cramped_room"
    folder.mkdir(parents=True)
    save_model(folder / "baseline.pt", {"format": "something else"})
    args = ["evaluate", "--agent", "baseline", "--partner", "h_proxy", "--layout", "cramped_room", "--games", "2",
            "--agent-index", "0"]
    with pytest.raises(SystemExit) as stop:
        main([*args, "--library", str(tmp_path)])
    out, err = capsys.readouterr()
    assert stop.value.code == 1 and "not a MESH PPO policy" in err and err.count("\n") == 1
    assert output_root() == default  # --library held only for that command
    assert artifact_path("train", "cramped_room", "baseline", library=tmp_path) == folder / "baseline.pt"
    assert artifact_path("train", "cramped_room", "baseline") != folder / "baseline.pt"
    save_model(folder / "strategy_0.pt", {"format": "something else"})
    with pytest.raises(ArtifactError, match="strategy_0.pt' is not a MESH PPO policy"):
        load("mesh", "cramped_room", library=tmp_path)  # the experts inside an agent come from DIR too
    load("mesh", "cramped_room")  # the shipped experts
    try:
        main(args)  # the shipped baseline
    except SystemExit as done:
        assert done.code in (0, None)
    assert "agent=baseline" in capsys.readouterr().out
