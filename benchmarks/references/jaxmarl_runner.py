"""Time JaxMARL's Overcooked on the CPU: ``jax.jit(jax.vmap(env.step))`` with random actions.

Run as a script with the Python of a virtualenv that has ``jaxmarl`` (never imported into mesh):
``python jaxmarl_runner.py --layouts a,b --batches 1,256 --seconds S --out FILE``. Two ways of
driving it are timed, both after compilation and with ``block_until_ready``: one jitted call per
step (``per_step``) and ``lax.scan`` over a chunk of steps inside one jitted call (``scan``),
which removes Python's dispatch cost. Each is timed in short blocks: ``peak`` is the best block,
``mean`` the whole run. Writes one JSON object.
"""

from __future__ import annotations

import argparse
import functools
import importlib.machinery
import importlib.util
import json
import os
import sys
import time
import warnings
from importlib.metadata import version

SCAN_CHUNK = 64
PER_STEP_BLOCK = 16
STDOUT = sys.stdout


@functools.cache
def _overcooked():
    """JaxMARL's Overcooked class and layouts, without importing its other environments.

    ``import jaxmarl`` imports every environment it ships (seconds of start-up); the parent
    packages are stood in by bare package modules (with a module spec, which the import machinery
    asks for) so only the Overcooked modules load. Falls back to the normal import if that fails.
    Loaded once: a second lookup of the stood-in package would fail (``find_spec`` refuses a module
    without a spec, the error that stopped every layout after the first).
    """
    try:
        spec = importlib.util.find_spec("jaxmarl")
        root = list(spec.submodule_search_locations)[0]
        for name, path in (("jaxmarl", root), ("jaxmarl.environments", os.path.join(root, "environments"))):
            if name not in sys.modules:
                package = importlib.machinery.ModuleSpec(name, None, is_package=True)
                package.submodule_search_locations = [path]
                mod = importlib.util.module_from_spec(package)
                mod.__path__ = [path]
                sys.modules[name] = mod
        from jaxmarl.environments.overcooked import Overcooked, overcooked_layouts  # noqa: PLC0415  jax/jaxmarl: optional reference simulator, importable only in the benchmark venv
    except (AttributeError, IndexError, ImportError):  # no package folder to stub: the plain import path
        for name in ("jaxmarl", "jaxmarl.environments"):
            sys.modules.pop(name, None)
        from jaxmarl.environments.overcooked import Overcooked, overcooked_layouts  # noqa: PLC0415  jax/jaxmarl: optional reference simulator, importable only in the benchmark venv
    return Overcooked, overcooked_layouts


def bench_layout(name: str, batch: int, seconds: float, seed: int, modes: list[str]) -> dict:
    """Steps per second (games x steps) of one layout at one batch size, per driving mode."""
    import jax  # noqa: PLC0415  jax/jaxmarl: optional reference simulator, importable only in the benchmark venv
    import jax.numpy as jnp  # noqa: PLC0415  jax/jaxmarl: optional reference simulator, importable only in the benchmark venv

    overcooked, layouts = _overcooked()
    env = overcooked(layout=layouts[name])
    reset = jax.jit(jax.vmap(env.reset))
    step = jax.jit(jax.vmap(env.step))
    key = jax.random.PRNGKey(seed)
    key, k_reset = jax.random.split(key)
    _, state = reset(jax.random.split(k_reset, batch))

    # Pre-generated random joint actions and step keys for the per-step loop.
    n_pre = max(256, SCAN_CHUNK)
    key, k_a, k_s = jax.random.split(key, 3)
    acts = jax.random.randint(k_a, (n_pre, 2, batch), 0, 6)
    keys = jax.random.split(k_s, n_pre * batch).reshape(n_pre, batch, -1)
    acts.block_until_ready()

    def one(i, st):
        return step(keys[i], st, {"agent_0": acts[i, 0], "agent_1": acts[i, 1]})

    res: dict = {"compile_s": 0.0, "obs_shape": [env.height, env.width, 26]}
    each = seconds / len(modes)
    if "per_step" in modes:
        t0 = time.perf_counter()
        obs, state, *_ = one(0, state)
        jax.block_until_ready(obs)
        res["compile_s"] += time.perf_counter() - t0
        res["obs_dtype"] = str(obs["agent_0"].dtype)
        for i in range(3):
            obs, state, *_ = one(i, state)
        jax.block_until_ready(obs)
        n, best = 0, float("inf")
        t_start = time.perf_counter()
        while True:
            t0 = time.perf_counter()
            for _ in range(PER_STEP_BLOCK):
                obs, state, *_ = one(n % n_pre, state)
                n += 1
            jax.block_until_ready(obs)
            t1 = time.perf_counter()
            best = min(best, t1 - t0)
            if t1 - t_start >= each:
                break
        res["per_step"] = {"peak": PER_STEP_BLOCK * batch / best, "mean": n * batch / (t1 - t_start)}

    def chunk(st, x):
        a, k = x
        ob, st, *_ = jax.vmap(env.step)(k, st, {"agent_0": a[0], "agent_1": a[1]})
        return st, jnp.sum(ob["agent_0"][:, 0, 0, 0])

    # The scan reads pre-generated actions and step keys too (the first SCAN_CHUNK of them).
    xs = (acts[:SCAN_CHUNK], keys[:SCAN_CHUNK])

    if "scan" in modes:
        scan = jax.jit(lambda st, x: jax.lax.scan(chunk, st, x))
        t0 = time.perf_counter()
        state, s = scan(state, xs)
        jax.block_until_ready(s)
        res["compile_s"] += time.perf_counter() - t0
        m, best = 0, float("inf")
        t_start = time.perf_counter()
        while True:
            t0 = time.perf_counter()
            state, s = scan(state, xs)
            jax.block_until_ready(s)
            t1 = time.perf_counter()
            best = min(best, t1 - t0)
            m += 1
            if t1 - t_start >= each:
                break
        res["scan"] = {"peak": SCAN_CHUNK * batch / best, "mean": m * SCAN_CHUNK * batch / (t1 - t_start)}
    done = [res[m] for m in ("per_step", "scan") if m in res]
    res["peak"] = max(d["peak"] for d in done)
    res["mean"] = max(d["mean"] for d in done)
    return res


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--layouts", required=True)
    parser.add_argument("--batches", default="1,256")
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the JSON here instead of stdout")
    parser.add_argument("--modes", default="per_step,scan", help="per_step and/or scan")
    parser.add_argument("--cache-dir", default=None, help="persistent XLA compilation cache folder")
    args = parser.parse_args()
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    warnings.filterwarnings("ignore")
    sys.stdout = sys.stderr  # keep stdout for the JSON whatever the libraries print
    import jax  # noqa: PLC0415  jax/jaxmarl: optional reference simulator, importable only in the benchmark venv

    if args.cache_dir:
        jax.config.update("jax_compilation_cache_dir", args.cache_dir)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)

    modes = args.modes.split(",")
    out = {"version": version("jaxmarl"), "jax": jax.__version__, "python": sys.version.split()[0],
           "device": str(jax.devices()[0]), "layouts": {}}
    for name in args.layouts.split(","):
        out["layouts"][name] = {str(b): bench_layout(name, int(b), args.seconds, args.seed, modes)
                                for b in args.batches.split(",")}
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(out, fh)
    else:
        json.dump(out, STDOUT)


if __name__ == "__main__":
    main()
