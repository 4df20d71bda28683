"""Print the Markdown tables of the pretrained library, read from its manifests (for docs/policies.md).

``mesh run library-report [--root DIR]`` prints: BC held-out accuracy/NLL vs the
majority predictor, BC+BC soups per 400 steps, θ_k per layout and strategy, and every PPO policy's
training steps, time and ``h_proxy`` reward in both positions (with Carroll et al.'s PPO_BC figure).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from mesh.env.layout import STUDY_LAYOUTS
from mesh.learn.irl_features import FEATURE_NAMES
from mesh.learn.runners import CARROLL_PPO_BC
from mesh.paths import write_or_print
from mesh.policies import artifacts


def _manifest(root: Path, protocol: str, layout: str, name: str) -> dict | None:
    path = root / protocol / layout / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def heldout_table(root: Path) -> str:
    """Held-out accuracy / NLL of bc_all (train protocol; held out: test split) and h_proxy (held out: train)."""
    lines = ["| layout | model | held-out | acc (non-STAY) | majority acc | NLL (non-STAY) | majority NLL "
             "| acc (all steps) | majority acc | NLL (all steps) | majority NLL |", "|" + "---|" * 11]
    for lay in STUDY_LAYOUTS:
        for name, held in (("bc_all", "test split"), ("h_proxy", "train split")):
            m = _manifest(root, "train", lay, name)
            if not m or "heldout" not in m["metrics"]:
                continue
            h = m["metrics"]["heldout"]
            a, am, b, bm = h["non_stay_steps"], h["non_stay_steps_majority"], h["all_steps"], h["all_steps_majority"]
            lines.append(f"| {lay} | {name} | {held} | {a['accuracy']:.3f} | {am['accuracy']:.3f} | {a['nll']:.3f} "
                         f"| {am['nll']:.3f} | {b['accuracy']:.3f} | {bm['accuracy']:.3f} | {b['nll']:.3f} "
                         f"| {bm['nll']:.3f} |")
    return "\n".join(lines)


def soups_table(root: Path) -> str:
    """BC+BC (self-play) soups per 400 steps, mean over both player orders, per model."""
    lines = ["| layout | protocol | model | teams | epochs | soups (chef 0 / chef 1) |", "|---|---|---|---|---|---|"]
    for proto in artifacts.PROTOCOLS:
        for lay in STUDY_LAYOUTS:
            folder = root / proto / lay
            if not folder.is_dir():
                continue
            for path in sorted(folder.glob("*.json")):
                m = json.loads(path.read_text())
                if m.get("kind") != "bc" or "bc_bc_soups" not in m["metrics"]:
                    continue
                s = m["metrics"]["bc_bc_soups"]
                lines.append(f"| {lay} | {proto} | {m['name']} | {len(m['metrics']['train_teams'])} "
                             f"| {m['metrics']['fit']['epochs']} | {s['agent_index_0']['soups_mean']:.2f} / "
                             f"{s['agent_index_1']['soups_mean']:.2f} |")
    return "\n".join(lines)


def theta_table(root: Path) -> str:
    """θ_k (unit-norm) per layout and strategy, with the number of teams."""
    head = " | ".join(FEATURE_NAMES)
    lines = [f"| protocol | layout | k | teams | {head} |", "|" + "---|" * (4 + len(FEATURE_NAMES))]
    for proto in artifacts.PROTOCOLS:
        for lay in STUDY_LAYOUTS:
            m = _manifest(root, proto, lay, "irl_theta")
            if not m:
                continue
            for k, unit in m["theta_unit"].items():
                teams = len(m["metrics"]["per_strategy"][k]["teams"])
                lines.append(f"| {proto} | {lay} | {k} | {teams} | " + " | ".join(f"{v:+.2f}" for v in unit) + " |")
    return "\n".join(lines)


def ppo_table(root: Path) -> str:
    """Every PPO policy: steps, training seconds, time to Carroll's level, h_proxy reward per position."""
    lines = ["| protocol | layout | policy | seed | start | steps | train s | to Carroll's level (s) "
             "| h_proxy reward p0 | h_proxy reward p1 | Carroll PPO_BC p0 / p1 |", "|" + "---|" * 11]
    for proto in artifacts.PROTOCOLS:
        for lay in STUDY_LAYOUTS:
            folder = root / proto / lay
            if not folder.is_dir():
                continue
            mans = [json.loads(path.read_text()) for path in sorted(folder.glob("*.json"))]
            mans = [m for m in mans if m.get("kind") == "ppo"]
            mans.sort(key=lambda m: (m["config"]["seed"], m["name"].split("-")[0] != "baseline", m["name"]))
            for m in mans:
                met, hp = m["metrics"], m["metrics"].get("h_proxy", {})
                target = CARROLL_PPO_BC.get(lay, ("", ""))
                reach = met.get("time_to_carroll_s")
                lines.append(f"| {proto} | {lay} | {m['name'].split('-')[0]} | {m['config']['seed']} "
                             f"| {m['config'].get('init_actor') or 'random'} | {met['env_steps'] / 1e6:.1f}M "
                             f"| {met['train_wall_s']:.0f} | {'—' if reach is None else f'{reach:.0f}'} "
                             f"| {hp.get('reward_mean_p0', float('nan')):.1f} "
                             f"| {hp.get('reward_mean_p1', float('nan')):.1f} | {target[0]} / {target[1]} |")
    return "\n".join(lines)


@dataclass
class Config:
    """Which library to read."""

    root: Path | None = field(default=None, metadata={"help": "Library root (default: the shipped one)."})
    md: Path | None = field(default=None, metadata={"output": "file", "help": (
        "Write the tables here instead of printing them (benchmarks/results/library_report.md holds the "
        "shipped library's).")})


def report(root: Path) -> str:
    """The four tables of the library at ``root``, as Markdown."""
    parts = ["# The shipped policy library, from its manifests", "",
             "_Written by `mesh run library-report --md benchmarks/results/library_report.md`; do not edit._", ""]
    for title, fn in (("Held-out action prediction", heldout_table), ("BC+BC soups per 400 steps", soups_table),
                      ("IRL θ_k (unit norm)", theta_table),
                      ("PPO policies", ppo_table)):
        parts += [f"### {title}", "", fn(root), ""]
    return "\n".join(parts)


def main(config: Config) -> int:
    """Print (or write) the four tables."""
    text = report(config.root or artifacts.pretrained_root())
    write_or_print(text if config.md else text.split("\n", 4)[4], config.md)
    return 0

