"""The reference simulators at pinned versions, each apart from mesh's own environment, and how
their runner scripts (this folder) are run: always in a subprocess, never inside the mesh process.

* overcooked-ai 1.1.0: its sdist, fetched with ``pip download`` into ``cache_dir()/sources`` and
  run from source by mesh's own Python with NumPy-1 shims (``overcooked_ai_runner.py``);
* JaxMARL 0.2.0: a virtual environment of its own, ``cache_dir()/references/jaxmarl-0.2.0``,
  installed from the pinned list ``jaxmarl-0.2.0.txt`` (jax, jaxlib, flax, chex... at the versions
  it was checked with, on the CPU);
* stable-baselines3 (:data:`SB3`): the training benchmark's reference loop, in mesh's environment.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

from mesh.errors import MeshError
from mesh.paths import cache_dir

OVERCOOKED_AI = "1.1.0"
JAXMARL = "0.2.0"
SB3 = "2.9.2"  # stable-baselines3, as `pip install stable-baselines3==2.9.2` (the version the training bench was run with)
HERE = Path(__file__).resolve().parent
JAXMARL_REQUIREMENTS = HERE / f"jaxmarl-{JAXMARL}.txt"


class BenchError(MeshError):
    """A reference simulator could not be set up or run."""


def overcooked_ai_source(fetch: bool = True) -> Path:
    """The ``src`` folder of the overcooked-ai 1.1.0 sdist extracted in the cache, fetched if absent.

    It lives in ``cache_dir()/sources/overcooked_ai-1.1.0-sdist`` (``sources/overcooked_ai-1.1.0``
    holds only the trial pickles: mesh.data.source). The sdist is fetched with ``pip download
    --no-deps`` and extracted into a temporary folder that is then renamed into place, so a crash
    never leaves a half-extracted copy.
    """
    sources = cache_dir() / "sources"
    name = f"overcooked_ai-{OVERCOOKED_AI}"
    target = sources / f"{name}-sdist"
    marker = target / "src" / "overcooked_ai_py" / "mdp" / "overcooked_mdp.py"
    if marker.is_file():
        return target / "src"
    if not fetch:
        raise BenchError(f"overcooked-ai {OVERCOOKED_AI} is not in {sources}.")
    sources.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=sources, prefix=".fetch-") as tmp:
        proc = subprocess.run(
            [sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:", "-q",
             f"overcooked-ai=={OVERCOOKED_AI}", "-d", tmp],
            capture_output=True, text=True, timeout=300,
        )
        archives = sorted(Path(tmp).glob("overcooked_ai-*.tar.gz"))
        if proc.returncode != 0 or not archives:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no archive"]
            raise BenchError(f"could not fetch overcooked-ai {OVERCOOKED_AI} with pip ({tail[0]}).")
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


def jaxmarl_python() -> Path:
    """The Python of the JaxMARL virtual environment that :func:`install_jaxmarl` makes."""
    return cache_dir() / "references" / f"jaxmarl-{JAXMARL}" / "bin" / "python"


def jax_cache() -> Path:
    """The persistent XLA compilation cache of the JaxMARL runs (so that later runs skip compiling)."""
    return cache_dir() / "jax-cache"


def install_jaxmarl() -> Path:
    """Create the JaxMARL virtual environment in the cache from the pinned list; return its Python.

    Nothing is installed into mesh's environment (its packages, jax and flax among them, no torch,
    live in the cache's ``references/jaxmarl-0.2.0``). pip is told ``--no-deps`` so that exactly
    the listed versions are what runs.
    """
    python = jaxmarl_python()
    venv = python.parent.parent
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, capture_output=True)
    proc = subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "-r", str(JAXMARL_REQUIREMENTS)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["unknown error"]
        raise BenchError(f"could not install jaxmarl {JAXMARL} into {venv} ({tail[0]}).")
    return python


def run_runner(python: str | Path, script: str, args: list[str], timeout: float) -> dict:
    """Run a runner script of this folder with ``python``; it writes its JSON result to ``--out``."""
    with tempfile.TemporaryDirectory(prefix="mesh-bench-") as tmp:
        out = Path(tmp) / "result.json"
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        env["JAX_PLATFORMS"] = "cpu"
        try:
            proc = subprocess.run([str(python), str(HERE / script), *args, "--out", str(out)],
                                  capture_output=True, text=True, timeout=timeout, cwd=tmp, env=env)
        except subprocess.TimeoutExpired:
            raise BenchError(f"{script} ran past {timeout:.0f} s.") from None
        if proc.returncode != 0 or not out.is_file():
            lines = proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"]
            raise BenchError(f"{script} failed: {lines[-1]}")
        return json.loads(out.read_text())
