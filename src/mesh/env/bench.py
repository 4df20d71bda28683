"""The engine benchmark: this engine's steps per second beside overcooked-ai's and JaxMARL's.

All three are timed in one run, on the same machine, so that the ratios are comparable even on
shared, noisy cores. The reference simulators never enter this process:

* overcooked-ai 1.1.0 (its sdist is found in ``cache_dir()/sources`` or fetched there with pip) is
  run by ``bench_scripts/overcooked_ai_runner.py`` in a subprocess of this Python, with shims for
  its NumPy-1 code;
* JaxMARL runs in a subprocess of a separate virtualenv's Python (default
  ``cache_dir()/bench-venv``, made by :func:`install_jaxmarl_venv`), on the CPU.

Our side is ``Engine.step`` on a batch plus an observation of both players every step
(:func:`mesh.env.featurize`, 96 features, or :func:`mesh.env.lossless`, the grid encoding),
with pre-generated random actions and numba compiled before timing.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from mesh.env import Engine, featurize, lossless
from mesh.errors import MeshError
from mesh.paths import cache_dir, portable_path

OVERCOOKED_AI_VERSION = "1.1.0"
JAXMARL_VERSION = "0.2.0"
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
_SCRIPTS = Path(__file__).with_name("bench_scripts")


class BenchError(MeshError):
    """A reference simulator could not be set up or run."""


# ---- locating the references --------------------------------------------------------------------

def overcooked_ai_source(fetch: bool = True) -> Path:
    """The ``src`` folder of the overcooked-ai 1.1.0 sdist extracted in the cache, fetched if absent.

    It lives in ``cache_dir()/sources/overcooked_ai-1.1.0-sdist``.
    The sdist is fetched with ``pip download --no-deps`` and extracted into a temporary folder
    that is then renamed into place, so a crash never leaves a half-extracted copy.
    """
    sources = cache_dir() / "sources"
    name = f"overcooked_ai-{OVERCOOKED_AI_VERSION}"
    # Its own folder: ``sources/overcooked_ai-1.1.0`` holds only the trial pickles (mesh.data.source).
    target = sources / f"{name}-sdist"
    marker = target / "src" / "overcooked_ai_py" / "mdp" / "overcooked_mdp.py"
    if marker.is_file():
        return target / "src"
    if not fetch:
        raise BenchError(f"overcooked-ai {OVERCOOKED_AI_VERSION} is not in {sources}.")
    sources.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=sources, prefix=".fetch-") as tmp:
        proc = subprocess.run(
            [sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:", "-q",
             f"overcooked-ai=={OVERCOOKED_AI_VERSION}", "-d", tmp],
            capture_output=True, text=True, timeout=300,
        )
        archives = sorted(Path(tmp).glob("overcooked_ai-*.tar.gz"))
        if proc.returncode != 0 or not archives:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no archive"]
            raise BenchError(f"could not fetch overcooked-ai {OVERCOOKED_AI_VERSION} with pip ({tail[0]}).")
        out = Path(tmp) / "x"
        try:
            with tarfile.open(archives[0]) as tar:
                tar.extractall(out, filter="data")
        except (tarfile.TarError, OSError) as exc:
            raise BenchError(f"the downloaded overcooked-ai archive is unreadable ({exc}).") from None
        try:
            os.replace(out / name, target)
        except OSError:
            if not marker.is_file():  # not a concurrent extraction that won the race
                raise
    return target / "src"


def default_jaxmarl_python() -> Path:
    """Where :func:`install_jaxmarl_venv` puts the benchmark virtualenv's Python."""
    return cache_dir() / "bench-venv" / "bin" / "python"


def install_jaxmarl_venv() -> Path:
    """Create ``cache_dir()/bench-venv`` with jaxmarl and a CPU jax, apart from the main environment.

    Its dependencies (jax, flax, chex, gymnax...; no torch) never touch mesh's environment.
    """
    python = default_jaxmarl_python()
    venv = python.parent.parent
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    proc = subprocess.run([str(python), "-m", "pip", "install", "-q", f"jaxmarl=={JAXMARL_VERSION}", "jax"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["unknown error"]
        raise BenchError(f"could not install jaxmarl into {venv} ({tail[0]}).")
    # Fill the XLA compilation cache once (a minute or two), so that --quick runs stay short.
    _run_script(python, "jaxmarl_runner.py",
                ["--layouts", ",".join(r[2] for r in LAYOUTS), "--batches", f"1,{JAX_BATCH}", "--seconds", "0.01",
                 "--cache-dir", str(cache_dir() / "jax-cache")], timeout=1800)
    return python


def _run_script(python: str | Path, script: str, args: list[str], timeout: float) -> dict:
    """Run a runner script in a subprocess; it writes its JSON result to the ``--out`` file."""
    with tempfile.TemporaryDirectory(prefix="mesh-bench-") as tmp:
        out = Path(tmp) / "result.json"
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        env["JAX_PLATFORMS"] = "cpu"
        try:
            proc = subprocess.run([str(python), str(_SCRIPTS / script), *args, "--out", str(out)],
                                  capture_output=True, text=True, timeout=timeout, cwd=tmp, env=env)
        except subprocess.TimeoutExpired:
            raise BenchError(f"{script} ran past {timeout:.0f} s.") from None
        if proc.returncode != 0 or not out.is_file():
            lines = proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"]
            raise BenchError(f"{script} failed: {lines[-1]}")
        return json.loads(out.read_text())


# ---- our side -------------------------------------------------------------------------------------

def _time_ours(name: str, batch: int, obs: str | None, seconds: float, seed: int = 0) -> dict:
    """Steps per second (games x steps) of Engine.step plus an observation of both players.

    Timed in blocks of 64k game-steps (about 20-40 ms at batch >= 256, like the references'
    blocks): ``peak`` is the best block, ``mean`` the whole run.
    """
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


def _min_ratio(ratios: list[float | None]) -> float | None:
    vals = [r for r in ratios if r is not None]
    return min(vals) if vals and len(vals) == len(ratios) else None


def run_engine_bench(quick: bool = False, overcooked_ai: bool = True, jaxmarl: bool = True,
                     jaxmarl_python: str | Path | None = None, layouts: list[str] | None = None,
                     seconds: float | None = None) -> dict:
    """Run the engine benchmark and return its report (see docs/benchmarks.md for the fields).

    ``quick`` times each case for a fraction of a second (the whole run fits in about 45 s once
    JaxMARL's compilation cache is warm). ``overcooked_ai`` / ``jaxmarl`` switch the reference
    runs off; a reference that is absent or fails is reported with its reason and its ratio is null.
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
            oc = _run_script(sys.executable, "overcooked_ai_runner.py",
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
    jpy = Path(jaxmarl_python) if jaxmarl_python else default_jaxmarl_python()
    if not jaxmarl:
        refs["jaxmarl"] = {"status": "skipped"}
    elif not jpy.exists():
        refs["jaxmarl"] = {"status": "absent", "reason": f"no Python at {portable_path(jpy)} (mesh bench engine --install-jaxmarl)"}
    else:
        t0 = time.perf_counter()
        batches = str(JAX_BATCH) if quick else f"1,{JAX_BATCH}"
        modes = "scan" if quick else "per_step,scan"
        try:
            jm = _run_script(jpy, "jaxmarl_runner.py",
                             ["--layouts", ",".join(r[2] for r in rows), "--batches", batches, "--modes", modes,
                              "--seconds", str(ref_s), "--cache-dir", str(cache_dir() / "jax-cache")],
                             timeout=300 + 10 * ref_s * len(rows))
            refs["jaxmarl"] = {"status": "ok", "version": jm["version"], "jax": jm["jax"], "python": portable_path(jpy),
                               "device": jm["device"], "modes": modes.split(","),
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

