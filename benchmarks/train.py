"""Training speed: the one PPO loop against the default loop of an older commit, side by side.

Two arms: ``single`` trains one PPO_BC policy (partner ``bc_all``, the actor started from its BC
network, the library's settings without the actor warm-up, so that every update is a full one) as
``mesh train`` does; ``together`` trains K such policies in one process as ``mesh train
--together K`` does. The old arm is the old commit's default (``overlap`` with its helper
``auto`` for one policy, ``multi`` for K), checked out with ``git archive`` into the cache
(:func:`old_source`, never tracked); the new arm is this checkout's ``src``. Each run is its own
subprocess with ``PYTHONPATH`` at its arm's source; the arms alternate for several rounds so that
the machine's load falls on both. Prints env steps per second per arm (the median of the rounds),
the ratio new / old, and the load average before and after (``--json`` for the report).

Run: ``mesh bench train --json`` (or load this file and run :func:`main` with typer).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import typer

# one timed run of K policies (K = 1: train_ppo) for STEPS env steps each; prints {"env_steps", "wall_s"}
_RUN = """
import json, shutil, sys, tempfile, time
from pathlib import Path
from mesh.agents.library import load
from mesh.learn.pipeline import DEFAULT_PPO
from mesh.learn.ppo import PPOConfig, train_ppo
k, steps = int(sys.argv[1]), int(sys.argv[2])
settings = {**DEFAULT_PPO, "actor_warmup_steps": 0, "total_steps": steps, "checkpoint_every": 10**9}
jobs = [(load("bc_all", "cramped_room", protocol="train", seed=s + 1), PPOConfig(seed=s, **settings)) for s in range(k)]
work = Path(tempfile.mkdtemp())
t0 = time.perf_counter()
if k == 1:
    train_ppo("cramped_room", jobs[0][0], jobs[0][1], work)
else:
    try:
        from mesh.learn.ppo import PolicyJob, train_many
    except ImportError:  # the old commit: its multi loop
        from mesh.learn.multi_ppo import PolicyJob, train_many
    train_many([PolicyJob("cramped_room", p, c, work / str(j)) for j, (p, c) in enumerate(jobs)])
wall = time.perf_counter() - t0
shutil.rmtree(work)
print(json.dumps({"env_steps": k * steps, "wall_s": wall}))
"""


def old_source(commit: str) -> Path:
    """The ``src`` folder of ``commit`` of this checkout, extracted once into the cache
    (``$MESH_CACHE/bench/src-<commit>/src``; never tracked)."""
    repo = Path(__file__).resolve().parents[1]
    full = subprocess.run(["git", "-C", str(repo), "rev-parse", commit], capture_output=True, text=True,
                          check=True).stdout.strip()
    base = Path(os.environ.get("MESH_CACHE", Path.home() / ".cache" / "mesh")) / "bench" / f"src-{full[:12]}"
    if not (base / "src").is_dir():
        base.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=base))
        archive = subprocess.run(["git", "-C", str(repo), "archive", full, "src"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive.stdout, check=True)
        (tmp / "src").rename(base / "src")
        tmp.rmdir()
    return base / "src"


def _timed(src: Path, k: int, steps: int) -> float:
    """Env steps per second of one run of K policies with the source at ``src``."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run([sys.executable, "-c", _RUN, str(k), str(steps)], env=env, check=True, capture_output=True,
                         text=True).stdout
    rep = json.loads(out.strip().splitlines()[-1])
    return rep["env_steps"] / rep["wall_s"]


def main(rounds: int = typer.Option(2, help="rounds; each runs every arm once, old and new alternating"),
         steps: int = typer.Option(1_024_000, help="env steps of the single-policy arm (51,200 per rollout; "
                                   "long enough that the start-up both arms pay does not set the ratio)"),
         together: int = typer.Option(9, help="K of the together arm (0: leave that arm out)"),
         together_steps: int = typer.Option(204_800, help="env steps per policy of the together arm"),
         old_commit: str = typer.Option("3415be1", help="the commit whose default loops are the old arm"),
         as_json: bool = typer.Option(False, "--json", help="print the JSON report")) -> None:
    """Env steps per second of the one PPO loop and the old default, side by side, and their ratio."""
    sources = {"old": old_source(old_commit), "new": Path(__file__).resolve().parents[1] / "src"}
    arms = [("single", 1, steps)] + ([("together", together, together_steps)] if together > 0 else [])
    load_before = list(os.getloadavg())
    runs: dict[str, dict[str, list[float]]] = {name: {"old": [], "new": []} for name, _, _ in arms}
    for r in range(rounds):
        for name, k, n in arms:
            for side in (("old", "new") if r % 2 == 0 else ("new", "old")):
                runs[name][side].append(_timed(sources[side], k, n))
    report = {"old_commit": old_commit, "rounds": rounds, "loadavg_before": load_before,
              "loadavg_after": list(os.getloadavg()), "arms": {}}
    for name, k, n in arms:
        old, new = (statistics.median(runs[name][s]) for s in ("old", "new"))
        report["arms"][name] = {"policies": k, "env_steps": k * n, "old_steps_per_s": round(old, 1),
                                "new_steps_per_s": round(new, 1), "ratio": round(new / old, 3),
                                "runs": {s: [round(x, 1) for x in v] for s, v in runs[name].items()}}
    if as_json:
        print(json.dumps(report, indent=2))
        return
    for name, arm in report["arms"].items():
        print(f"{name} (K={arm['policies']}): old {arm['old_steps_per_s']:,.0f} env steps/s, "
              f"new {arm['new_steps_per_s']:,.0f}, new / old {arm['ratio']:.2f}x")
    print(f"load average before {report['loadavg_before']}, after {report['loadavg_after']}")
