"""Compare the responses of two fine-tuning recipes on the validation partners.

A design choice on validation partners, the ground-truth responses' fine-tuning recipe:
``mesh run ground-truth-recipe --library DIR [--games N] [--json OUT]``
plays the shipped responses (``gt_br:<k>``, ``gt_generalist``) and those of the library DIR (the
same names, trained with another recipe, e.g. ``mesh run ground-truth --responses-only
--response-config n_envs=32 --out DIR``) with every *validation* partner of every layout, both
seats, training seeds 0-2, and prints per layout the soups of the generalist and of the matched
response with each class, and the oracle gain (matched minus generalist, paired by partner).
The test partners are not touched.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from mesh.experiments import ConfigError
from mesh.experiments.ground_truth.evaluation import oracle_gain, play_named
from mesh.policies import artifacts

LAYOUTS = ("cramped_room", "asymmetric_advantages", "coordination_ring", "forced_coordination", "counter_circuit")
NAMES = ["gt_br:0", "gt_br:1", "gt_generalist"]


def measure(layout: str, games: int, seeds: tuple[int, ...], library: Path | None = None) -> dict:
    """Soups by class of the generalist and the matched response, and the oracle gain per seat (the
    agents and partners of ``library`` first, else the shipped ones)."""
    frame = play_named(NAMES, layout, "validation", games, seeds, library=library)
    by = frame.groupby(["agent", "label"])["soups"].mean()
    gain = oracle_gain(frame)
    return {"generalist": [float(by[("gt_generalist", k)]) for k in (0, 1)],
            "matched": [float(by[(f"gt_br:{k}", k)]) for k in (0, 1)],
            "oracle_gain_by_seat": [float(d) for d in gain["diff"]]}


SEEDS = (0, 1, 2)


@dataclass
class Config:
    """``mesh run ground-truth-recipe``'s options."""

    library: Path = field(metadata={"help": "library root with the other recipe's responses"})
    games: int = field(default=10, metadata={"help": "games per validation partner per seat and training seed"})
    json: Path | None = field(default=None, metadata={"help": "write the measurements as JSON here"})

    def __post_init__(self) -> None:
        missing = [lay for lay in LAYOUTS for s in SEEDS
                   if not (Path(self.library) / "train" / lay / f"{artifacts.seeded_name('gt_generalist', s)}.pt").is_file()]
        if missing:  # else the shipped responses would be read twice and compared with themselves
            raise ConfigError(f"{self.library} holds no gt_generalist of every layout and training seed 0-2 "
                              f"(first missing: {missing[0]}); train them with mesh run ground-truth --responses-only.")


def main(config: Config) -> int:
    """Both recipes' responses with every validation partner, a table row per layout and recipe."""
    a = config
    seeds = SEEDS
    out: dict = {"games_per_partner": a.games, "train_seeds": list(seeds), "split": "validation", "layouts": {}}
    print("| layout | responses | generalist: cooks, servers | matched: cooks, servers | oracle gain chef 0, chef 1 |")
    print("|---|---|---|---|---|")
    for layout in LAYOUTS:
        shipped = measure(layout, a.games, seeds)
        other = measure(layout, a.games, seeds, a.library)
        out["layouts"][layout] = {"shipped": shipped, "other": other}
        for name, m in (("shipped", shipped), ("other recipe", other)):
            print(f"| {layout} | {name} | {m['generalist'][0]:.2f}, {m['generalist'][1]:.2f} | "
                  f"{m['matched'][0]:.2f}, {m['matched'][1]:.2f} | "
                  f"{m['oracle_gain_by_seat'][0]:+.2f}, {m['oracle_gain_by_seat'][1]:+.2f} |", flush=True)
    if a.json:
        a.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


__all__ = ["Config", "main", "measure"]
