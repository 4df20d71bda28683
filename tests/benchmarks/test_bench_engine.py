"""The engine benchmark's report shape (our side only; the reference runs are switched off), and the
overcooked-ai runner when its sdist is in the cache. ``benchmarks/engine.py`` is loaded by its path."""

from __future__ import annotations

import importlib
import json
import sys

import pytest

from mesh.cli import main
from mesh.cli.bench import load_benchmark
from mesh.errors import MeshError

bench = load_benchmark("engine")
runners = importlib.import_module("benchmarks.references.runners")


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
    rep = bench.run_engine_bench(quick=True, overcooked_ai=False, python=tmp_path / "no-python",
                                 layouts=["counter_circuit"], seconds=0.02)
    assert rep["references"]["jaxmarl"]["status"] == "absent"
    assert rep["speedup_vs_jaxmarl"] is None


def test_min_ratio_needs_every_layout():
    assert bench._min_ratio([3.0, 2.0]) == 2.0
    assert bench._min_ratio([3.0, None]) is None
    assert bench._min_ratio([]) is None


def test_unknown_layout_is_a_user_error():
    with pytest.raises(MeshError):
        bench.run_engine_bench(layouts=["no_such_kitchen"], overcooked_ai=False, jaxmarl=False)


def test_cli_prints_json_only(capsys):
    with pytest.raises(SystemExit) as done:
        main(["bench", "engine", "--json", "--quick", "--no-overcooked-ai", "--no-jaxmarl",
              "--layout", "forced_coordination", "--seconds", "0.02"])
    out = capsys.readouterr().out
    assert done.value.code == 0, out
    rep = json.loads(out)
    assert list(rep["layouts"]) == ["forced_coordination"]
    assert "speedup_vs_overcooked_ai" in rep and "speedup_vs_jaxmarl" in rep


def test_the_jaxmarl_pins_are_exact_versions():
    lines = [ln for ln in runners.JAXMARL_REQUIREMENTS.read_text().splitlines() if ln and not ln.startswith("#")]
    pins = dict(ln.split("==") for ln in lines)
    assert len(pins) == len(lines) and pins["jaxmarl"] == runners.JAXMARL
    assert {"jax", "jaxlib", "flax", "chex", "gymnax", "numpy"} <= set(pins)


def test_overcooked_ai_runner_when_cached():
    try:
        src = runners.overcooked_ai_source(fetch=False)
    except runners.BenchError:
        pytest.skip("overcooked-ai 1.1.0 is not in the cache (run `mesh bench engine` once)")
    res = runners.run_runner(sys.executable, "overcooked_ai_runner.py",
                             [str(src), "--layouts", "forced_coordination", "--seconds", "0.05"], timeout=120)
    row = res["layouts"]["forced_coordination"]
    assert res["version"] == "1.1.0" and row["steps"] > 0 and row["peak"] >= row["mean"] > 0


def test_jaxmarl_runner_when_installed():
    python = runners.jaxmarl_python()
    if not python.exists():
        pytest.skip("the JaxMARL environment is not in the cache (`mesh bench engine --install-jaxmarl`)")
    res = runners.run_runner(python, "jaxmarl_runner.py",  # two layouts: the second lookup once failed
                             ["--layouts", "cramped_room,forced_coord", "--batches", "1", "--modes", "scan",
                              "--seconds", "0.05", "--cache-dir", str(runners.jax_cache())], timeout=600)
    assert res["version"] == runners.JAXMARL and set(res["layouts"]) == {"cramped_room", "forced_coord"}
    assert all(v["1"]["peak"] >= v["1"]["mean"] > 0 for v in res["layouts"].values())
