"""The load benchmark (``benchmarks/study.py``) runs end to end through ``mesh bench study`` (its timing
figures belong to the benchmark, not to a test: only a sanity bound is checked here)."""

from __future__ import annotations

import json
import subprocess
import sys


def _mesh(*args: str, timeout: float = 900) -> subprocess.CompletedProcess:  # a hang guard (exports at load 10)
    return subprocess.run([sys.executable, "-m", "mesh.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_bench_study_runs_with_exports_during_games():
    r = _mesh("bench", "study", "--json", "--games", "8", "--seconds", "3", "--exports", "1",
              "--agent", "greedy", "--agent", "random")
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads(r.stdout)
    print("bench:", [{k: ph[k] for k in ("games", "exports", "p99_lateness_ms", "export_s")} for ph in rep["phases"]])
    assert [ph["exports"] for ph in rep["phases"]] == [0, 1]
    for ph in rep["phases"]:
        assert ph["games_completed"] == 8 and ph["max_concurrent_games"] >= 4 and not ph["errors"]
        assert ph["ticks"] >= 8 * 20
        assert ph["p99_lateness_ms"] < 1000.0  # sanity only: the games kept ticking
    assert len(rep["phases"][1]["export_s"]) == 1
