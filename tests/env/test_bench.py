"""The engine benchmark's report shape (our side only; the reference runs are switched off)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from mesh.cli.bench import app
from mesh.env import bench


def test_quick_report_shape_without_references():
    rep = bench.run_engine_bench(quick=True, overcooked_ai=False, jaxmarl=False, layouts=["cramped_room"],
                                 seconds=0.05)
    assert rep["speedup_vs_overcooked_ai"] is None and rep["speedup_vs_jaxmarl"] is None
    assert rep["quick"] is True
    assert rep["batch"] == {"vs_overcooked_ai": bench.BIG_BATCH, "vs_jaxmarl": bench.JAX_BATCH}
    assert rep["references"] == {"overcooked_ai": {"status": "skipped"}, "jaxmarl": {"status": "skipped"}}
    row = rep["layouts"]["cramped_room"]
    assert set(row["mesh"]) == {"step_featurize_b4096", "step_featurize_b256", "step_lossless_b256"}
    assert all(v > 0 for v in row["mesh"].values()) and all(v > 0 for v in row["mesh_mean"].values())
    assert all(row["mesh"][k] >= row["mesh_mean"][k] for k in row["mesh"])  # peak block >= whole run
    assert row["names"] == {"overcooked_ai": "cramped_room", "jaxmarl": "cramped_room"}
    assert {"cpu", "cpus", "numba", "numpy"} <= set(rep["machine"])
    assert rep["durations_s"]["total"] > 0
    json.dumps(rep)  # plain JSON types only


def test_absent_jaxmarl_python_is_reported_null(tmp_path):
    rep = bench.run_engine_bench(quick=True, overcooked_ai=False, jaxmarl_python=tmp_path / "no-python",
                                 layouts=["counter_circuit"], seconds=0.02)
    assert rep["references"]["jaxmarl"]["status"] == "absent"
    assert rep["speedup_vs_jaxmarl"] is None


def test_min_ratio_needs_every_layout():
    assert bench._min_ratio([3.0, 2.0]) == 2.0
    assert bench._min_ratio([3.0, None]) is None
    assert bench._min_ratio([]) is None


def test_unknown_layout_is_a_user_error():
    with pytest.raises(bench.MeshError):
        bench.run_engine_bench(layouts=["no_such_kitchen"], overcooked_ai=False, jaxmarl=False)


def test_cli_prints_json_only():
    result = CliRunner().invoke(app, ["engine", "--json", "--quick", "--no-overcooked-ai", "--no-jaxmarl",
                                      "--layout", "forced_coordination", "--seconds", "0.02"])
    assert result.exit_code == 0, result.output
    rep = json.loads(result.stdout)
    assert list(rep["layouts"]) == ["forced_coordination"]
    assert "speedup_vs_overcooked_ai" in rep and "speedup_vs_jaxmarl" in rep


def test_overcooked_ai_runner_when_cached():
    try:
        src = bench.overcooked_ai_source(fetch=False)
    except bench.BenchError:
        pytest.skip("overcooked-ai 1.1.0 is not in the cache (run `mesh bench engine` once)")
    import sys

    res = bench._run_script(sys.executable, "overcooked_ai_runner.py",
                            [str(src), "--layouts", "forced_coordination", "--seconds", "0.05"], timeout=120)
    row = res["layouts"]["forced_coordination"]
    assert res["version"] == "1.1.0" and row["steps"] > 0 and row["peak"] >= row["mean"] > 0
