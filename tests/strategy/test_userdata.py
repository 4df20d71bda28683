"""Your own event files: CSV/JSONL, timestamps, layouts, protocols, fixed alphabets, bad files."""

from __future__ import annotations

import json

import pytest

from mesh.strategy import StrategyError
from mesh.strategy.batch import file_sources
from mesh.strategy.pipeline import Settings, recognise_layout
from mesh.strategy.synthetic import generating_family, sample_teams

QUICK = Settings(n_hidden_grid=(2,), n_restarts=1, n_stability_seeds=0)


def _write_jsonl(path, layouts=("kitchen", "garage")):
    seqs, _ = sample_teams(generating_family("roles2"), teams_per_group=2, length_range=(20, 30), seed=1)
    with path.open("w") as fh:
        for li, layout in enumerate(layouts):
            for team, seq in seqs.items():
                for i, sym in enumerate(seq):
                    player, sub = divmod(int(sym), 7)
                    fh.write(json.dumps({
                        "layout": layout, "team": f"{layout}-{team}", "time": f"2024-05-01T10:{i // 60:02d}:{i % 60:02d}",
                        "player": ["human", "robot"][player], "subtask": f"task{sub}", "split": "train" if li == 0 else "test",
                    }) + "\n")
    return path


def test_jsonl_with_timestamps_and_layouts(tmp_path):
    path = _write_jsonl(tmp_path / "events.jsonl")
    sources = file_sources(path, "all", None)
    assert [s.layout for s in sources] == ["kitchen", "garage"]
    assert sources[0].alphabet.players == ("human", "robot")
    result = recognise_layout(sources[0].table, "kitchen", "all", sources[0].alphabet, QUICK)
    assert result["n_teams"] == 4 and result["alphabet"]["symbols"][0] == "human:task0"
    assert result["strategies"][0]["soups"] is None  # no score and no serve_soup subtask


def test_layout_selection_and_train_protocol(tmp_path):
    path = _write_jsonl(tmp_path / "events.jsonl")
    assert [s.layout for s in file_sources(path, "train", None)] == ["kitchen"]
    with pytest.raises(StrategyError, match="no rows for layout 'attic'"):
        file_sources(path, "all", ["attic"])


def test_train_protocol_needs_a_split_column(tmp_path):
    path = tmp_path / "e.csv"
    path.write_text("team,time,player,subtask\na,1,0,x\n")
    with pytest.raises(StrategyError, match="needs a 'split' column"):
        file_sources(path, "train", None)


def test_fixed_subtasks_reject_other_names(tmp_path):
    path = tmp_path / "e.csv"
    path.write_text("team,time,player,subtask\n" + "".join(f"a,{i},0,{'x' if i % 2 else 'zz'}\n" for i in range(12)))
    src = file_sources(path, "all", None, subtasks=["x", "y"])[0]
    with pytest.raises(StrategyError, match="Unknown subtask name 'zz' in team 'a'"):
        recognise_layout(src.table, src.layout, "all", src.alphabet, QUICK)


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("e.txt", "team,time\n", "must end in .csv or .jsonl"),
        ("e.csv", "team,time,player\na,1,0\n", "lacks the column"),
        ("e.csv", "team,time,player,subtask\n", "has no rows"),
        ("e.csv", "team,time,player,subtask\na,soon,0,x\n", "neither a number nor a timestamp"),
    ],
)
def test_bad_files_are_one_sentence(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(StrategyError, match=message):
        file_sources(path, "all", None)


def test_missing_file(tmp_path):
    with pytest.raises(StrategyError, match="does not exist"):
        file_sources(tmp_path / "nope.csv", "all", None)
