"""The simulator feeds the analysis (the load benchmark's test: tests/benchmarks/test_bench_study.py)."""

from __future__ import annotations

import json
import subprocess
import sys

from mesh.study.export import load_tidy


def _mesh(*args: str, timeout: float = 900) -> subprocess.CompletedProcess:  # a hang guard (exports at load 10)
    return subprocess.run([sys.executable, "-m", "mesh.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_simulate_then_analyze(tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text('layouts = ["cramped_room", "asymmetric_advantages"]\nround_s = 9.0\n'
                   'agents = ["greedy", "random"]\n')
    db = f"sqlite:///{tmp_path}/sim.db"
    r = _mesh("study", "simulate", "--participants", "6", "--db", db, "--config", str(cfg), "--seed", "3", "--json")
    assert r.returncode == 0, r.stdout + r.stderr[-2000:]
    res = json.loads(r.stdout)
    assert res["completed"] == 6 and res["rounds"] == 24
    tidy = load_tidy(db)
    rounds = tidy["rounds"]
    assert len(rounds) == 24 and rounds[["q1", "q2", "q3", "q4"]].notna().all().all()
    assert set(rounds["agent"]) == {"greedy", "random"} and len(tidy["preferences"]) == 12
    assert res["zero_soup_rounds"] == int((rounds["soups"] == 0).sum())  # reported, and warned about
    # The favoured agent (greedy, which also cooks more) gets higher ratings on average.
    means = rounds.assign(s=rounds[["q1", "q2", "q3", "q4"]].sum(axis=1)).groupby("agent")["s"].mean()
    assert means["greedy"] > means["random"]
    a = _mesh("study", "analyze", "--db", db, "--out", str(tmp_path / "an"), "--json")
    assert a.returncode == 0, a.stderr[-2000:]
    assert json.loads(a.stdout)["n_participants"] == 6
