"""The engine: this engine's batched step + observation against overcooked-ai and JaxMARL, side by side.

All three are timed in one run, on the same machine, so that the ratios are comparable even on
shared, noisy cores. The reference simulators never enter this process
(:mod:`benchmarks.references.runners`): overcooked-ai 1.1.0 runs from its sdist in a subprocess of
this Python, with shims for its NumPy-1 code; JaxMARL 0.2.0 runs in a subprocess of its own pinned
virtual environment in the cache, on the CPU.

Our side is ``Engine.step`` on a batch plus an observation of both players every step
(:func:`mesh.env.featurize`, 96 features, or :func:`mesh.env.lossless`, the grid encoding),
with pre-generated random actions and numba compiled before timing. docs/benchmarks.md lists
the report's fields.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import typer

from benchmarks.references.runners import (
    JAXMARL,
    BenchError,
    install_jaxmarl,
    jax_cache,
    overcooked_ai_source,
    run_runner,
)
from benchmarks.references.runners import jaxmarl_python as pinned_jaxmarl_python
from mesh.errors import MeshError
from mesh.paths import portable_path

# (our name, overcooked-ai 1.1.0's name, JaxMARL 0.2.0's name)
LAYOUTS = (
    ("cramped_room", "cramped_room", "cramped_room"),
    ("asymmetric_advantages", "asymmetric_advantages", "asymm_advantages"),
    ("coordination_ring", "coordination_ring", "coord_ring"),
    ("forced_coordination", "forced_coordination", "forced_coord"),
    ("counter_circuit", "counter_circuit_o_1order", "counter_circuit"),
)
BIG_BATCH = 4096  # ours, against overcooked-ai's single game
JAX_BATCH = 256  # ours and JaxMARL's
HORIZON = 400  # games are reset every HORIZON steps, as an episode loop would


# ---- our side -------------------------------------------------------------------------------------

def _time_ours(name: str, batch: int, obs: str | None, seconds: float, seed: int = 0) -> dict:
    """Steps per second (games x steps) of Engine.step plus an observation of both players.

    Timed in blocks of 64k game-steps (about 20-40 ms at batch >= 256, like the references'
    blocks): ``peak`` is the best block, ``mean`` the whole run.
    """
    import numpy as np  # noqa: PLC0415  heavy: `mesh bench engine --help` reads only main's signature

    from mesh.env import Engine, featurize, lossless  # noqa: PLC0415  heavy: as above

    eng = Engine(name)
    lay = eng.layout
    start = eng.reset(batch)
    state = start.copy()
    rng = np.random.default_rng(seed)
    acts = rng.integers(0, 6, size=(64, batch, 2))
    if obs == "featurize":
        buf = np.empty((batch, 2, 96), np.float32)

        def observe():
            featurize(lay, state, out=buf)
    elif obs == "lossless":
        buf = np.empty((batch, 2, lay.height, lay.width, 26), np.float32)

        def observe():
            lossless(lay, state, horizon=HORIZON, out=buf)
    else:
        def observe():
            pass
    for k in range(3):  # compile or load the numba kernels
        eng.step(state, acts[k])
        observe()
    state.assign(slice(None), start)
    block = max(1, min(HORIZON, 65536 // batch))  # steps per timed block
    n = 0
    best = float("inf")
    t_start = time.perf_counter()
    while True:
        t0 = time.perf_counter()
        for _ in range(block):
            if n % HORIZON == 0 and n:
                state.assign(slice(None), start)
            eng.step(state, acts[n % 64])
            observe()
            n += 1
        t1 = time.perf_counter()
        best = min(best, t1 - t0)
        if t1 - t_start >= seconds:
            return {"peak": block * batch / best, "mean": n * batch / (t1 - t_start)}


def _ours(names: list[str], quick: bool, seconds: float) -> dict:
    cases = [(f"step_featurize_b{BIG_BATCH}", BIG_BATCH, "featurize"),
             (f"step_featurize_b{JAX_BATCH}", JAX_BATCH, "featurize"),
             (f"step_lossless_b{JAX_BATCH}", JAX_BATCH, "lossless")]
    if not quick:
        cases += [(f"step_b{BIG_BATCH}", BIG_BATCH, None), ("step_featurize_b1", 1, "featurize"),
                  ("step_lossless_b1", 1, "lossless")]
    return {name: {key: _time_ours(name, batch, obs, seconds) for key, batch, obs in cases} for name in names}


# ---- the whole run ----------------------------------------------------------------------------

def _machine() -> dict:
    import numba  # noqa: PLC0415  heavy: `mesh bench engine --help` reads only main's signature
    import numpy as np  # noqa: PLC0415  heavy: as above

    model = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": model, "cpus": cpus, "load_average": list(os.getloadavg()),
            "platform": platform.platform(), "python": platform.python_version(),
            "numpy": np.__version__, "numba": numba.__version__}


def _where(python: Path) -> str:
    """An environment's Python as a report shows it: its folder made portable, the link itself not followed
    (a virtual environment's ``bin/python`` links to the system's interpreter)."""
    return f"{portable_path(python.parent)}/{python.name}"


def _min_ratio(ratios: list[float | None]) -> float | None:
    vals = [r for r in ratios if r is not None]
    return min(vals) if vals and len(vals) == len(ratios) else None


def run_engine_bench(quick: bool = False, overcooked_ai: bool = True, jaxmarl: bool = True,
                     python: str | Path | None = None, layouts: list[str] | None = None,
                     seconds: float | None = None) -> dict:
    """Run the engine benchmark and return its report (see docs/benchmarks.md for the fields).

    ``quick`` times each case for a fraction of a second (the whole run fits in about 45 s once
    JaxMARL's compilation cache is warm). ``overcooked_ai`` / ``jaxmarl`` switch the reference
    runs off; a reference that is absent or fails is reported with its reason and its ratio is null.
    ``python``: the Python of a JaxMARL environment (default: the cache's pinned one).
    """
    t_start = time.perf_counter()
    rows = [r for r in LAYOUTS if layouts is None or r[0] in layouts]
    if not rows:
        raise MeshError(f"no known layout among {layouts}; choose from {[r[0] for r in LAYOUTS]}.")
    names = [r[0] for r in rows]
    ours_s = seconds if seconds is not None else (0.25 if quick else 1.5)
    ref_s = seconds if seconds is not None else (0.4 if quick else 3.0)
    durations: dict[str, float] = {}
    refs: dict[str, dict] = {}

    t0 = time.perf_counter()
    ours = _ours(names, quick, ours_s)
    durations["mesh"] = time.perf_counter() - t0

    oc: dict | None = None
    if overcooked_ai:
        t0 = time.perf_counter()
        try:
            src = overcooked_ai_source()
            oc = run_runner(sys.executable, "overcooked_ai_runner.py",
                             [str(src), "--layouts", ",".join(r[1] for r in rows), "--seconds", str(ref_s)],
                             timeout=120 + 10 * ref_s * len(rows))
            refs["overcooked_ai"] = {"status": "ok", "version": oc["version"], "source": portable_path(src),
                                     "measured": "get_state_transition + featurize_state (both players), 1 game"}
        except (BenchError, OSError, subprocess.SubprocessError) as exc:
            refs["overcooked_ai"] = {"status": "failed", "reason": str(exc)}
        durations["overcooked_ai"] = time.perf_counter() - t0
    else:
        refs["overcooked_ai"] = {"status": "skipped"}

    jm: dict | None = None
    jpy = Path(python) if python else pinned_jaxmarl_python()
    if not jaxmarl:
        refs["jaxmarl"] = {"status": "skipped"}
    elif not jpy.exists():
        refs["jaxmarl"] = {"status": "absent", "reason": f"no Python at {_where(jpy)} (mesh bench engine --install-jaxmarl)"}
    else:
        t0 = time.perf_counter()
        batches = str(JAX_BATCH) if quick else f"1,{JAX_BATCH}"
        modes = "scan" if quick else "per_step,scan"
        try:
            jm = run_runner(jpy, "jaxmarl_runner.py",
                             ["--layouts", ",".join(r[2] for r in rows), "--batches", batches, "--modes", modes,
                              "--seconds", str(ref_s), "--cache-dir", str(jax_cache())],
                             timeout=300 + 10 * ref_s * len(rows))
            refs["jaxmarl"] = {"status": "ok", "version": jm["version"], "jax": jm["jax"], "python": _where(jpy),
                               "device": jm["device"], "modes": modes.split(","),
                               "pinned": "benchmarks/references/jaxmarl-0.2.0.txt" if python is None else None,
                               "measured": "jit(vmap(env.step)) incl. its lossless observation (uint8); "
                                           "the faster of per-step calls and lax.scan"}
        except (BenchError, OSError, subprocess.SubprocessError, json.JSONDecodeError) as exc:
            refs["jaxmarl"] = {"status": "failed", "reason": str(exc)}
        durations["jaxmarl"] = time.perf_counter() - t0

    table: dict[str, dict] = {}
    vs_oc: list[float | None] = []
    vs_jm: list[float | None] = []
    vs_jm_feat: list[float | None] = []
    for name, oc_name, jm_name in rows:
        mine = ours[name]
        entry: dict = {"names": {"overcooked_ai": oc_name, "jaxmarl": jm_name},
                       "mesh": {k: v["peak"] for k, v in mine.items()},
                       "mesh_mean": {k: v["mean"] for k, v in mine.items()}}
        r_oc = r_jm = r_jm_feat = None
        if oc is not None:
            o = oc["layouts"][oc_name]
            entry["overcooked_ai"] = {"step_featurize_b1": o["peak"], "step_featurize_b1_mean": o["mean"],
                                      "step_only_b1_mean": o["step_per_s"], "planner_setup_s": o["planner_setup_s"],
                                      "steps_timed": o["steps"]}
            r_oc = mine[f"step_featurize_b{BIG_BATCH}"]["peak"] / o["peak"]
        if jm is not None:
            j = jm["layouts"][jm_name]
            entry["jaxmarl"] = {f"step_b{b}": v["peak"] for b, v in j.items()}
            entry["jaxmarl"].update({f"step_b{b}_mean": v["mean"] for b, v in j.items()})
            entry["jaxmarl"]["detail"] = j
            theirs = j[str(JAX_BATCH)]["peak"]
            r_jm = mine[f"step_lossless_b{JAX_BATCH}"]["peak"] / theirs
            r_jm_feat = mine[f"step_featurize_b{JAX_BATCH}"]["peak"] / theirs
        entry["speedup_vs_overcooked_ai"] = r_oc
        entry["speedup_vs_jaxmarl"] = r_jm
        entry["speedup_vs_jaxmarl_featurize"] = r_jm_feat
        vs_oc.append(r_oc)
        vs_jm.append(r_jm)
        vs_jm_feat.append(r_jm_feat)
        table[name] = entry

    def mean_ratio(ours_key: str, ref: str, ref_key: str) -> float | None:
        vals = [row["mesh_mean"][ours_key] / row[ref][ref_key] if ref in row else None for row in table.values()]
        return _min_ratio(vals)

    from_means = {
        "speedup_vs_overcooked_ai": mean_ratio(f"step_featurize_b{BIG_BATCH}", "overcooked_ai", "step_featurize_b1_mean"),
        "speedup_vs_jaxmarl": mean_ratio(f"step_lossless_b{JAX_BATCH}", "jaxmarl", f"step_b{JAX_BATCH}_mean"),
        "speedup_vs_jaxmarl_featurize": mean_ratio(f"step_featurize_b{JAX_BATCH}", "jaxmarl", f"step_b{JAX_BATCH}_mean"),
    }
    durations["total"] = time.perf_counter() - t_start
    return {
        "speedup_vs_overcooked_ai": _min_ratio(vs_oc),
        "speedup_vs_jaxmarl": _min_ratio(vs_jm),
        "speedup_vs_jaxmarl_featurize": _min_ratio(vs_jm_feat),
        "speedups_from_means": from_means,
        "definitions": {
            "speedup_vs_overcooked_ai": f"min over layouts of our step+featurize at batch {BIG_BATCH} / "
                                        "overcooked-ai step+featurize_state, one game",
            "speedup_vs_jaxmarl": f"min over layouts of our step+lossless at batch {JAX_BATCH} / JaxMARL "
                                  f"jit(vmap(step)) at batch {JAX_BATCH} (its step returns its lossless grid)",
            "speedup_vs_jaxmarl_featurize": "the same with our 96-feature featurize instead of lossless",
            "units": "steps per second = games x steps per second; observations of both players each step",
            "timing": "every case is timed in blocks of 10-60 ms; the ratios use each side's best block "
                      "('peak', least disturbed by other load on shared cores); '_mean' fields are whole runs",
        },
        "quick": quick,
        "batch": {"vs_overcooked_ai": BIG_BATCH, "vs_jaxmarl": JAX_BATCH},
        "seconds_per_case": {"mesh": ours_s, "references": ref_s},
        "layouts": table,
        "references": refs,
        "machine": _machine(),
        "durations_s": durations,
    }



def _warm_jax_cache(python: Path) -> None:
    """Compile every case once into the XLA cache (a minute or two), so that ``--quick`` runs stay short."""
    run_runner(python, "jaxmarl_runner.py",
               ["--layouts", ",".join(r[2] for r in LAYOUTS), "--batches", f"1,{JAX_BATCH}", "--seconds", "0.01",
                "--cache-dir", str(jax_cache())], timeout=1800)


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v / 1e6:.2f}M" if v >= 1e6 else f"{v / 1e3:.1f}k" if v >= 1e3 else f"{v:.0f}"


def _print_table(rep: dict) -> None:
    from rich.console import Console  # noqa: PLC0415  heavy: `mesh bench engine --help` reads only main's signature
    from rich.table import Table  # noqa: PLC0415  heavy: as above

    big, jb = rep["batch"]["vs_overcooked_ai"], rep["batch"]["vs_jaxmarl"]
    table = Table(title="Steps per second (games x steps, both players observed each step)")
    cols = ("layout", f"mesh\nfeat\nb{big}", "oc-ai\nfeat\nb1", "x\noc-ai", f"mesh\nlossless\nb{jb}",
            f"mesh\nfeat\nb{jb}", f"jaxmarl\nstep\nb{jb}", "x\njaxmarl")
    for col in cols:
        table.add_column(col, justify="left" if col == "layout" else "right", no_wrap=True)
    for name, row in rep["layouts"].items():
        mine = row["mesh"]
        oc = row.get("overcooked_ai", {})
        jm = row.get("jaxmarl", {})
        r_oc, r_jm = row["speedup_vs_overcooked_ai"], row["speedup_vs_jaxmarl"]
        table.add_row(name, _fmt(mine[f"step_featurize_b{big}"]), _fmt(oc.get("step_featurize_b1")),
                      f"{r_oc:.0f}" if r_oc else "-", _fmt(mine[f"step_lossless_b{jb}"]),
                      _fmt(mine[f"step_featurize_b{jb}"]), _fmt(jm.get(f"step_b{jb}")),
                      f"{r_jm:.1f}" if r_jm else "-")
    console = Console(width=max(Console().width, 110))
    console.print(table)
    console.print("feat = step + featurize (96 features); lossless = step + lossless grid; x = speed-up; "
                  "x jaxmarl uses lossless")
    for key in ("speedup_vs_overcooked_ai", "speedup_vs_jaxmarl", "speedup_vs_jaxmarl_featurize"):
        v = rep[key]
        console.print(f"{key}: {'null' if v is None else f'{v:.1f}'}")
    for ref, info in rep["references"].items():
        if info["status"] != "ok":
            console.print(f"{ref}: {info['status']}" + (f" ({info['reason']})" if "reason" in info else ""))
    load = ", ".join(f"{x:.2f}" for x in rep["machine"]["load_average"])
    console.print(f"took {rep['durations_s']['total']:.1f} s; load average at the end {load}")


def main(
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON only."),
    quick: bool = typer.Option(False, "--quick", help="Short timings (about 45 s in all)."),
    jaxmarl_python: Path | None = typer.Option(
        None, help="Python of an environment with jaxmarl (default: the cache's pinned references/jaxmarl-0.2.0)."),
    install_jaxmarl_env: bool = typer.Option(
        False, "--install-jaxmarl", help="First install the pinned JaxMARL environment into the cache."),
    overcooked_ai: bool = typer.Option(True, help="Time overcooked-ai 1.1.0 (fetched into the cache)."),
    jaxmarl: bool = typer.Option(True, help="Time JaxMARL's Overcooked when its environment exists."),
    layout: list[str] | None = typer.Option(None, help="Only these layouts (repeatable)."),
    seconds: float | None = typer.Option(None, min=0.01, help="Seconds per timed case (overrides --quick's)."),
) -> None:
    """This engine's batched step + observation against overcooked-ai and JaxMARL, side by side."""
    if install_jaxmarl_env:
        typer.echo(f"installing jaxmarl {JAXMARL} and its pinned packages into {pinned_jaxmarl_python().parent.parent}, "
                   "then filling the XLA cache", err=True)
        _warm_jax_cache(install_jaxmarl())
    rep = run_engine_bench(quick=quick, overcooked_ai=overcooked_ai, jaxmarl=jaxmarl, python=jaxmarl_python,
                           layouts=layout or None, seconds=seconds)
    if as_json:
        typer.echo(json.dumps(rep, indent=2))
    else:
        _print_table(rep)
