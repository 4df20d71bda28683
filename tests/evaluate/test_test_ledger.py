"""The test-split ledger: test-split evaluations append one whole line each, others append nothing."""

from __future__ import annotations

import json
import multiprocessing

import pytest

from mesh.cli import main
from mesh.evaluate import test_ledger
from mesh.experiments.ground_truth import evaluation as ground_truth
from mesh.paths import repo_root


@pytest.fixture
def ledger(tmp_path, monkeypatch):
    path = tmp_path / "ledger.jsonl"
    monkeypatch.setenv(test_ledger.ENV, str(path))
    return path


def _mesh(args: list[str], capsys) -> str:
    try:
        main(args)
    except SystemExit as done:
        assert done.code in (0, None), capsys.readouterr().err
    return capsys.readouterr().out


def test_a_test_split_evaluation_appends_one_line(ledger, capsys):
    args = ["evaluate", "--agent", "random", "--partner", "h_proxy", "--layout", "cramped_room", "--games", "1",
            "--horizon", "10", "--agent-index", "0", "--train-seed", "0", "--train-seed", "1"]
    _mesh(args, capsys)
    _mesh(args, capsys)
    rows = test_ledger.read(ledger)
    assert len(rows) == 2
    row = rows[0]
    assert row["command"] == ("mesh evaluate --agent random --partner h_proxy --layout cramped_room --games 1 "
                              "--agent-index 0 --horizon 10 --train-seed 0 --train-seed 1")
    assert row["agents"] == ["random"] and row["partners"] == ["h_proxy"] and row["split"] == "test"
    assert row["layouts"] == ["cramped_room"] and row["seeds"] == {"seed": 0, "train_seeds": [0, 1]}
    assert row["date"].endswith("Z") and row["result"] == [] and "commit" in row and "dirty" in row


def test_train_and_validation_evaluations_append_nothing(ledger, capsys):
    _mesh(["evaluate", "--agent", "random", "--partner", "bc_all", "--layout", "cramped_room", "--games", "1",
           "--horizon", "10", "--agent-index", "0"], capsys)
    _mesh(["evaluate", "--agent", "random", "--partner", "gt:validation", "--layout", "cramped_room", "--games", "1",
           "--horizon", "10", "--agent-index", "0"], capsys)
    assert not ledger.exists()


def test_a_ground_truth_test_partner_by_name_is_a_test_evaluation(ledger, capsys):
    _mesh(["evaluate", "--agent", "random", "--partner", "gt:cook3", "--layout", "cramped_room", "--games", "1",
           "--horizon", "10", "--agent-index", "0"], capsys)  # a validation partner
    assert not ledger.exists()
    _mesh(["evaluate", "--agent", "random", "--partner", "gt:cook4", "--layout", "cramped_room", "--games", "1",
           "--horizon", "10", "--agent-index", "0"], capsys)  # a test partner
    assert [r["partners"] for r in test_ledger.read(ledger)] == [["gt:cook4"]]


def test_which_names_are_test_split():
    names = ["h_proxy", "h_population", "h_chef:t1:0", "h_all", "gt:test", "gt:cook4", "gt:cook0", "gt:train",
             "gt:validation", "gt:irl", "bc_all", "bc:1", "baseline", "mesh"]
    assert test_ledger.test_split_names(names, "train", ["cook4"]) == names[:6]
    assert test_ledger.test_split_names(names, "all", ["cook4"]) == [*names[:6], "bc_all", "bc:1"]


def test_strategy_labels_of_the_test_split_are_recorded(ledger, capsys, monkeypatch):
    labels = {"teams": {}, "skipped": {}, "k": 2, "in_sample": False}  # the labelling itself: tests/strategy
    monkeypatch.setattr("mesh.strategy.verify.assign", lambda layout, protocol, split: labels)
    _mesh(["strategies", "assign", "--layout", "cramped_room", "--split", "train", "--json"], capsys)
    assert not ledger.exists()
    _mesh(["strategies", "assign", "--layout", "cramped_room", "--json"], capsys)
    (row,) = test_ledger.read(ledger)
    assert row["command"] == "mesh strategies assign --layout cramped_room --json"
    assert row["agents"] == ["strategies:train"] and row["split"] == "test"


def _append_many(path: str, worker: int) -> None:
    for i in range(40):
        test_ledger.append({"worker": worker, "i": i, "pad": str(worker) * 50_000}, path)


def test_concurrent_appends_do_not_interleave(tmp_path):
    path = tmp_path / "ledger.jsonl"
    context = multiprocessing.get_context("fork")
    workers = [context.Process(target=_append_many, args=(str(path), w)) for w in range(4)]
    for p in workers:
        p.start()
    for p in workers:
        p.join()
        assert p.exitcode == 0
    rows = [json.loads(line) for line in path.read_text().splitlines()]  # every line whole
    assert sorted((r["worker"], r["i"]) for r in rows) == [(w, i) for w in range(4) for i in range(40)]
    assert all(r["pad"] == str(r["worker"]) * 50_000 for r in rows)


def test_appending_keeps_what_is_there(ledger):
    ledger.write_text('{"command": "older", "recorded": "recorded from docs/results.md"}\n')
    test_ledger.record("mesh evaluate x", ["a"], ["h_proxy"], ["cramped_room"], {"seed": 0})
    assert [r["command"] for r in test_ledger.read()] == ["older", "mesh evaluate x"]


def test_the_ledger_command_lists_the_lines(ledger, capsys):
    assert "no evaluation has touched the test split" in _mesh(["ledger"], capsys)
    test_ledger.record("mesh evaluate --agent mesh --partner h_population --all", ["mesh"], ["h_population"],
                       ["cramped_room", "forced_coordination"], {"seed": 0}, "out.json")
    out = _mesh(["ledger"], capsys)
    assert "mesh with h_population (test) on cramped_room, forced_coordination" in out
    assert "$ mesh evaluate --agent mesh --partner h_population --all" in out and "1 candidates" in out
    assert [r["agents"] for r in json.loads(_mesh(["ledger", "--json"], capsys))] == [["mesh"]]


def test_a_broken_line_is_one_clear_error(ledger, capsys):
    ledger.write_text("{not json\n")
    with pytest.raises(SystemExit) as stop:
        main(["ledger"])
    err = capsys.readouterr().err
    assert stop.value.code == 1 and "line 1 of the test ledger" in err and err.count("\n") == 1


def test_without_the_variable_the_checkout_keeps_the_ledger(monkeypatch):
    monkeypatch.delenv(test_ledger.ENV, raising=False)
    if repo_root() is None:
        pytest.skip("not running from a checkout")
    assert test_ledger.ledger_path(project=True) == repo_root() / "benchmarks" / "test_ledger.jsonl"


def test_a_users_own_evaluation_never_writes_the_committed_ledger(tmp_path, monkeypatch, capsys):
    """`mesh evaluate` with a test-split partner records in the user's cache, says so, and leaves the
    checkout's committed ledger as it was; `mesh ledger` lists both ledgers."""
    monkeypatch.delenv(test_ledger.ENV, raising=False)
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    (tmp_path / "home" / "my-library").mkdir(parents=True)  # a `mesh train --out ~/my-library` library
    committed = test_ledger.ledger_path(project=True)
    before = committed.read_bytes() if committed.is_file() else b""
    try:
        main(["evaluate", "--agent", "stay", "--partner", "h_proxy", "--layout", "cramped_room", "--games", "1",
              "--horizon", "5", "--library", str(tmp_path / "home" / "my-library")])
    except SystemExit as done:
        assert done.code in (0, None)
    err = capsys.readouterr().err
    user = tmp_path / "cache" / "test_ledger.jsonl"
    assert "touched the test split" in err and "$MESH_CACHE/test_ledger.jsonl" in err
    assert [row["partners"] for row in test_ledger.read(user)] == [["h_proxy"]]
    (row,) = test_ledger.read(user)  # the user's folders named by symbol, never one machine's absolute path
    assert row["library"] == "~/my-library" and row["command"].endswith("--library ~/my-library")
    assert (committed.read_bytes() if committed.is_file() else b"") == before
    assert test_ledger.ledgers()[-1] == user
    out = _mesh(["ledger"], capsys)
    assert "stay with h_proxy" in out and "$MESH_CACHE/test_ledger.jsonl" in out


def test_the_ground_truth_evaluation_is_recorded(ledger, tmp_path, monkeypatch, capsys):
    result = {"means": [{"agent": "gt-adapt"}, {"agent": "baseline"}], "recogniser": {"agent": "baseline"}}
    monkeypatch.setattr(ground_truth, "evaluate_layout", lambda layout, n, seeds: {**result, "layout": layout})
    monkeypatch.setattr(ground_truth, "report_lines", lambda results: ["report"])
    with pytest.raises(SystemExit) as done:
        main(["run", "ground-truth-eval", "--layout", "cramped_room", "--games", "2", "--json", str(tmp_path / "gt.json")])
    assert done.value.code == 0
    (row,) = test_ledger.read(ledger)
    assert row["command"] == f"mesh run ground-truth-eval --layout cramped_room --games 2 --json {tmp_path}/gt.json"
    assert row["agents"] == ["gt-adapt", "baseline"] and row["partners"] == ["gt:test"]
    assert row["result"] == [f"{tmp_path}/gt.json"] and row["seeds"]["train_seeds"] == [0]


def test_the_ground_truth_diagnostics_record_the_test_partners_they_play(ledger, monkeypatch):
    from mesh.experiments.ground_truth import why

    monkeypatch.setattr(why, "partner_games", lambda *a, **k: (None, None))
    monkeypatch.setattr(why, "separability", lambda games: {"cv_accuracy": {}})
    monkeypatch.setattr(why, "recogniser_variants", lambda *a: {"mean_ari_label": 0.0})
    monkeypatch.setattr(why, "crossplay", lambda *a, **k: {"by_class": {}, "disagreement": {}})
    why.main(why.Config(layout="cramped_room", split="validation", crossplay_split=["validation"]))
    assert test_ledger.read(ledger) == []  # validation partners only: nothing to record
    why.main(why.Config(layout="cramped_room", teammate=["baseline"]))
    (row,) = test_ledger.read(ledger)
    assert row["command"] == "mesh run ground-truth-why --layout cramped_room --teammate baseline"
    assert row["agents"] == ["baseline", "gt_br:0", "gt_br:1", "gt_generalist"] and row["partners"] == ["gt:test"]


# Edits made before this check existed that say nothing on the line: (commit, line date) -> what changed.
UNMARKED_EDITS = {("a58ce91e6c", "2026-12-20T20:20:53Z"): "the merge wrote $MESH_CACHE for an absolute --out folder"}


def test_the_committed_ledger_only_ever_grows():
    """Every commit that changed the ledger kept each line of its parents' versions, in order (a
    merge interleaves two parents' lines), and changed a line only where it says it was edited by
    hand (an ``edited`` or ``recorded`` field, on the line of the same date)."""
    import shutil
    import subprocess

    root = repo_root()
    if root is None or shutil.which("git") is None:
        pytest.skip("not a git checkout")
    rel = "benchmarks/test_ledger.jsonl"

    def git(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True)

    log = git("log", "--format=%H %P", "--", rel)
    rows = [line.split() for line in log.stdout.splitlines()]
    if log.returncode != 0 or len(rows) < 2:
        pytest.skip("the ledger has no committed history here (a shallow clone or an archive)")
    checked = 0
    for commit, *parents in rows:
        new = git("show", f"{commit}:{rel}").stdout.splitlines()
        for parent in parents:
            shown = git("show", f"{parent}:{rel}")
            if shown.returncode != 0:
                continue  # the parent has no ledger yet
            at = 0
            for i, line in enumerate(shown.stdout.splitlines()):
                date = json.loads(line)["date"]
                match = next((j for j in range(at, len(new)) if new[j] == line or _by_hand(new[j], date)
                              or ((commit[:10], date) in UNMARKED_EDITS and json.loads(new[j])["date"] == date)),
                             None)
                assert match is not None, (f"{commit[:10]} removed or changed line {i + 1} of its parent "
                                           f"{parent[:10]}'s ledger without saying so")
                at = match + 1
            checked += 1
    assert checked >= 1


def _by_hand(text: str, date: str) -> bool:
    row = json.loads(text)
    return row["date"] == date and bool(row.get("edited") or row.get("recorded"))
