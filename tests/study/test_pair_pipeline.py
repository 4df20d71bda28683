"""A lab's own team data, end to end: bot pairs play a custom kitchen through the study server
(`mesh study simulate --mode human-human`), `mesh data import --study` turns the database into
trials, and verify, subtasks, strategies fit --input, train (tiny settings) and evaluate take them
by the imported layout's name."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from mesh.cli import app

KITCHEN = '''{
    "grid":  """XXXPXXX
                O 1   O
                X   2 X
                XDXXXSX""",
    "cook_time": 10,
    "start_bonus_orders": [],
    "start_all_orders" : [{ "ingredients" : ["onion", "onion", "onion"]}],
    "rew_shaping_params": None
}
'''


def _run(*args: str) -> dict | list:
    res = CliRunner().invoke(app, list(args))
    assert res.exit_code == 0, (args, res.output, res.exception)
    out = res.stdout.strip()
    return json.loads(out[out.index("{"):] if args[0] == "train" else out.splitlines()[-1])


def test_human_human_study_to_trained_agents(tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("MESH_STRATEGY_RESULTS", raising=False)
    kitchen = tmp_path / "kitchen.layout"
    kitchen.write_text(KITCHEN, encoding="utf-8")
    db = f"sqlite:///{tmp_path}/lab.db"
    monkeypatch.chdir(tmp_path)  # the layout given as a relative path, as in the recipe of docs/study.md
    sim = _run("study", "simulate", "--mode", "human-human", "--layout", "kitchen.layout", "--participants", "12",
               "--concurrency", "12", "--db", db, "--json")
    assert sim["completed"] == 12 and sim["rounds"] == 12  # six games, each a round for both partners

    imp = _run("data", "import", "--study", db, "--name", "lab", "--json")
    assert imp["trials"] == 6 and imp["layouts"] == {"lab_kitchen": 6} and len(imp["test_trials"]) == 2
    ver = _run("data", "verify", "--layout", "lab_kitchen", "--json")
    assert ver["trials"] == 6 and ver["matched"] == ver["transitions"] == ver["reward_matched"] == 2400
    assert ver["failures"] == []  # replayed exactly, with the kitchen's own cook time (10)
    sub = _run("data", "subtasks", "--layout", "lab_kitchen", "--out", str(tmp_path / "subtasks.csv"), "--json")
    assert len(sub) == 6 and all(r["trial_id"].startswith("lab_kitchen-pair-") for r in sub)

    fit = _run("strategies", "fit", "--input", str(tmp_path / "subtasks.csv"), "--layout", "lab_kitchen",
               "--restarts", "2", "--stability-seeds", "0", "--json")
    k = fit["lab_kitchen"]["k"]
    assert k >= 1
    report = _run("train", "--layout", "lab_kitchen", "--protocol", "all", "--steps", "2000", "--eval-games", "0",
                  "--eval-every", "0", "--no-progress", "--json")
    jobs = {r["job"] for r in report["results"]}
    assert {"lab_kitchen/all/bc", "lab_kitchen/all/baseline"} <= jobs
    assert {f"lab_kitchen/all/strategy_{i}" for i in range(k)} <= jobs  # one policy per recognised strategy
    rows = _run("evaluate", "--agent", "mesh", "--partner", "h_proxy", "--layout", "lab_kitchen", "--protocol", "all",
                "--games", "2", "--json")
    assert [r["layout"] for r in rows] == ["lab_kitchen", "lab_kitchen"] and all(r["games"] == 2 for r in rows)
