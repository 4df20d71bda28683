"""Learning curves of two PPO loops on top of each other: reward with ``h_proxy`` against env steps.

For every training seed of the PPO_BC baseline (``baseline``, ``baseline-s<k>``) in a run's
library folders this reads the ``h_proxy`` checks written during training (``eval_p0`` /
``eval_p1`` of ``<name>.curve.csv``, every ``--eval-every`` steps) and the final 100-game check of
its manifest (``metrics.h_proxy``), and draws the mean of both positions per seed (thin) and over
the seeds (bold), one panel per layout, with Carroll et al.'s PPO_BC level. A run may name several
library folders: each seed is read from the first that has it. The summary gives, per run and
layout, the final reward per position over the seeds (mean and SD) and each seed's training
wall time until the checks first met Carroll's level in both positions.

    python -m mesh.learn.loop_curves --run sb3=DIR[,DIR] --run overlap=DIR --layout cramped_room \\
        --layout counter_circuit --out docs/figures/training/loops.png [--json summary.json]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from mesh.learn.figures import finish_panel, layout_panels, save_figure
from mesh.learn.ppo import read_curve
from mesh.learn.runners import CARROLL_PPO_BC, time_to_target


def seed_curve(folders: list[Path], protocol: str, layout: str, seed: int) -> dict[str, Any] | None:
    """One seed's h_proxy checks ``[(env_steps, mean of both positions)]``, its final check and its
    time to Carroll's level, from the first folder holding its manifest; None when none does."""
    name = "baseline" if seed == 0 else f"baseline-s{seed}"
    for folder in folders:
        man = folder / protocol / layout / f"{name}.json"
        if not man.is_file():
            continue
        metrics = json.loads(man.read_text()).get("metrics", {})
        rows = read_curve(man.with_name(f"{name}.curve.csv"))
        points = [(r["env_steps"], (r["eval_p0"] + r["eval_p1"]) / 2) for r in rows
                  if "eval_p0" in r and "eval_p1" in r]
        final = metrics.get("h_proxy") or {}
        if "reward_mean_p0" in final:
            points.append((float(metrics.get("env_steps", rows[-1]["env_steps"] if rows else math.nan)),
                           (final["reward_mean_p0"] + final["reward_mean_p1"]) / 2))
        return {"points": points, "final_p0": final.get("reward_mean_p0"), "final_p1": final.get("reward_mean_p1"),
                "time_to_carroll_s": time_to_target(rows, layout), "train_wall_s": metrics.get("train_wall_s"),
                "loop": metrics.get("loop", "sb3"), "folder": str(folder)}
    return None


def _stat(xs: list[float]) -> dict[str, float | int | None]:
    xs = [x for x in xs if x is not None]
    if not xs:
        return {"mean": None, "sd": None, "n": 0}
    return {"mean": round(float(np.mean(xs)), 1), "sd": round(float(np.std(xs, ddof=1)), 1) if len(xs) > 1 else None,
            "n": len(xs)}


def compare(runs: dict[str, list[Path]], layouts: list[str], protocol: str = "train",
            seeds: tuple[int, ...] = (0, 1, 2)) -> dict[str, Any]:
    """Per run and layout: every seed's curve and the summary over the seeds."""
    out: dict[str, Any] = {}
    for label, folders in runs.items():
        out[label] = {}
        for lay in layouts:
            per_seed = {s: c for s in seeds if (c := seed_curve(folders, protocol, lay, s)) is not None}
            out[label][lay] = {
                "seeds": per_seed,
                "final_p0": _stat([c["final_p0"] for c in per_seed.values()]),
                "final_p1": _stat([c["final_p1"] for c in per_seed.values()]),
                "time_to_carroll_s": {s: c["time_to_carroll_s"] for s, c in per_seed.items()},
                "carroll": CARROLL_PPO_BC.get(lay)}
    return out


def figure(result: dict[str, Any], layouts: list[str], out: Path) -> Path:
    """The curves of every run, one panel per layout."""
    fig, axes = layout_panels(len(layouts), 4.2)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, lay in zip(axes[0], layouts, strict=True):
        for colour, (label, per_layout) in zip(colours, result.items(), strict=False):
            seeds = per_layout[lay]["seeds"]
            grid: dict[float, list[float]] = {}
            for c in seeds.values():
                xs, ys = zip(*c["points"], strict=True) if c["points"] else ((), ())
                ax.plot(np.asarray(xs) / 1e6, ys, color=colour, lw=0.7, alpha=0.45, marker=".", ms=2)
                for x, y in c["points"]:
                    grid.setdefault(round(x / 1e5) * 1e5, []).append(y)
            xs = sorted(grid)
            ax.plot(np.asarray(xs) / 1e6, [np.mean(grid[x]) for x in xs], color=colour, lw=1.8,
                    label=f"{label} ({len(seeds)} seeds)")
        finish_panel(ax, lay, 2, "Carroll PPO_BC + H_proxy")
        ax.legend(fontsize=6, loc="lower right", framealpha=0.6)
    axes[0][0].set_ylabel("reward with h_proxy (mean of both positions)", fontsize=8)
    return save_figure(fig, out)


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m mesh.learn.loop_curves", description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="append", required=True, help="LABEL=DIR[,DIR...] (repeatable)")
    ap.add_argument("--layout", action="append", required=True)
    ap.add_argument("--protocol", default="train")
    ap.add_argument("--out", type=Path, required=True, help="the figure (PNG)")
    ap.add_argument("--json", type=Path, help="also write the summary here")
    a = ap.parse_args(argv)
    runs = {}
    for item in a.run:
        label, sep, dirs = item.partition("=")
        if not sep or not label or not dirs:
            ap.error(f"--run takes LABEL=DIR[,DIR], got {item!r}")
        runs[label] = [Path(d) for d in dirs.split(",")]
    result = compare(runs, a.layout, a.protocol)
    figure(result, a.layout, a.out)
    summary = {label: {lay: {k: v for k, v in r.items() if k != "seeds"} for lay, r in per.items()}
               for label, per in result.items()}
    text = json.dumps(summary, indent=2)
    if a.json:
        a.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
