"""Same learning per env step: PPO_BC learning curves of the one PPO loop against the old default.

Trains the library's PPO_BC baseline (partner ``bc_all``, the actor starting from its BC network,
the pipeline's settings: ``mesh.learn.pipeline.DEFAULT_PPO``) with fewer total steps, on each
layout and seed, once with this checkout's loop and once with the old default (the ``overlap``
loop of commit 3415be1, checked out by ``benchmarks/train.py``'s :func:`old_source` into a cache
folder). Each run is its own subprocess with ``PYTHONPATH`` at its arm's source. The old arm's
curves are kept in the cache (its source never changes) and reused; the new arm always trains.

Reports, at every env step both arms recorded (one row per rollout), the soups per episode of
each arm: mean over seeds and the seed spread (min, max), whether the new loop's mean lies
within the old loop's spread (or above, or below it), whether the two spreads overlap, and the
difference of the means.

Run: ``mesh bench train_curves --json`` (or load this file and run :func:`main` with typer).
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import typer

# one training run: a PPO_BC baseline on LAYOUT with SEED for STEPS env steps into WORKDIR (both arms'
# sources have these names; the old one picks its own default loop)
_RUN = """
import sys, torch
from mesh.agents.library import load
from mesh.learn.pipeline import DEFAULT_PPO
from mesh.learn.ppo import PPOConfig, train_ppo
layout, seed, steps, workdir = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
cfg = PPOConfig(total_steps=steps, seed=seed, checkpoint_every=10**9, **DEFAULT_PPO)
partner = load("bc_all", layout, protocol="train", seed=seed + 1)
train_ppo(layout, partner, cfg, workdir)
"""


def _bench_train():
    spec = importlib.util.spec_from_file_location("bench_train", Path(__file__).with_name("train.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _train(src: Path, layout: str, seed: int, steps: int, workdir: Path) -> list[dict[str, float]]:
    workdir.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONPATH": str(src)}
    subprocess.run([sys.executable, "-c", _RUN, layout, str(seed), str(steps), str(workdir)], env=env, check=True,
                   stdout=subprocess.DEVNULL)
    return _curve_rows(workdir)


def _stats(xs: list[float]) -> dict[str, float]:
    return {"mean": round(sum(xs) / len(xs), 3), "min": round(min(xs), 3), "max": round(max(xs), 3)}


def compare(old: dict[int, list[dict]], new: dict[int, list[dict]]) -> dict:
    """Per matched env step: each arm's soups per episode over seeds and whether the new mean lies in
    the old spread; ``within`` counts those steps."""
    def by_step(runs: dict[int, list[dict]]) -> dict[int, list[float]]:
        out: dict[int, list[float]] = {}
        for rows in runs.values():
            for r in rows:
                out.setdefault(int(r["env_steps"]), []).append(r["soups_mean"])
        return out

    o, n = by_step(old), by_step(new)
    steps = sorted(s for s in o if s in n and len(o[s]) == len(old) and len(n[s]) == len(new))
    rows = []
    for s in steps:
        so, sn = _stats(o[s]), _stats(n[s])
        rows.append({"env_steps": s, "old": so, "new": sn, "new_minus_old": round(sn["mean"] - so["mean"], 3),
                     "new_within_old_spread": so["min"] <= sn["mean"] <= so["max"],
                     "spreads_overlap": sn["min"] <= so["max"] and so["min"] <= sn["max"]})
    return {"rows": rows, "matched_steps": len(rows), "within": sum(r["new_within_old_spread"] for r in rows),
            "spreads_overlap": sum(r["spreads_overlap"] for r in rows),
            "new_above_old_spread": sum(r["new"]["mean"] > r["old"]["max"] for r in rows),
            "new_below_old_spread": sum(r["new"]["mean"] < r["old"]["min"] for r in rows),
            "mean_new_minus_old": round(sum(r["new_minus_old"] for r in rows) / max(1, len(rows)), 3),
            "final": rows[-1] if rows else None}


def main(layouts: str = typer.Option("cramped_room,counter_circuit", help="comma-separated layouts"),
         seeds: int = typer.Option(3, help="PPO seeds per layout and arm (0 .. seeds-1)"),
         steps: int = typer.Option(1_000_000, help="env steps per run (the library's own: 4M-6M)"),
         jobs: int = typer.Option(1, help="runs at the same time"),
         arms: str = typer.Option("old,new", help="which arms train (old: the old commit's loop, cached)"),
         old_commit: str = typer.Option("3415be1", help="the commit whose default loop is the old arm"),
         out: Path = typer.Option(None, help="also write the JSON report here"),
         as_json: bool = typer.Option(False, "--json", help="print the JSON report")) -> None:
    """Train PPO_BC curves with both loops and compare soups per episode at matched env steps."""
    bench = _bench_train()
    old_src = bench.old_source(old_commit)
    new_src = Path(__file__).resolve().parents[1] / "src"
    cache = old_src.parent / "curves"
    lays = [x for x in layouts.split(",") if x]
    t0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="mesh-curves-"))

    def run(arm: str, layout: str, seed: int) -> tuple[str, str, int, list[dict]]:
        if arm == "old":
            folder = cache / f"{layout}-s{seed}-{steps}"
            done = folder / "done"
            if not done.exists():
                _train(old_src, layout, seed, steps, folder)
                done.write_text("")
            return arm, layout, seed, _curve_rows(folder)
        return arm, layout, seed, _train(new_src, layout, seed, steps, tmp / f"{layout}-s{seed}")

    tasks = [(arm, lay, s) for lay in lays for s in range(seeds) for arm in ("old", "new") if arm in arms.split(",")]
    try:
        with ThreadPoolExecutor(max(1, jobs)) as pool:
            results = list(pool.map(lambda t: run(*t), tasks))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    report = {"old_commit": old_commit, "steps": steps, "seeds": seeds, "layouts": {},
              "wall_s": round(time.perf_counter() - t0, 1), "loadavg": list(os.getloadavg())}
    for lay in lays:
        old = {s: rows for arm, la, s, rows in results if arm == "old" and la == lay}
        new = {s: rows for arm, la, s, rows in results if arm == "new" and la == lay}
        report["layouts"][lay] = compare(old, new)
    text = json.dumps(report, indent=2)
    if out is not None:
        Path(out).write_text(text + "\n")
    if as_json:
        print(text)
        return
    for lay, cmp in report["layouts"].items():
        print(f"{lay}: at {cmp['matched_steps']} matched steps the new mean lies within the old seed spread at "
              f"{cmp['within']}, above it at {cmp['new_above_old_spread']}, below it at {cmp['new_below_old_spread']}; "
              f"the spreads overlap at {cmp['spreads_overlap']}; mean difference new - old "
              f"{cmp['mean_new_minus_old']:+.2f} soups")
        for r in cmp["rows"]:
            print(f"  {r['env_steps']:>9}  old {r['old']['mean']:6.2f} [{r['old']['min']:.2f}, {r['old']['max']:.2f}]"
                  f"  new {r['new']['mean']:6.2f} [{r['new']['min']:.2f}, {r['new']['max']:.2f}]"
                  f"  {'in' if r['new_within_old_spread'] else 'OUT'}")


def _curve_rows(folder: Path) -> list[dict[str, float]]:
    with open(folder / "curve.csv", newline="") as fh:
        return [{k: float(v) for k, v in r.items() if v} for r in csv.DictReader(fh)]
