"""Choose the testbed's response recipe on the validation partners (never the test split).

Five candidates, each with the same total compute per adaptive cook (2 × S PPO steps):
``scratch`` (each response trained from a random start for S steps), ``finetune`` (a base cook
trained with every training partner for S steps, each response fine-tuned from it for S / 2) and
``memory`` (the same, base and responses seeing the history window as ``hidden_history`` does),
``shaped`` (``finetune`` with the order's shaping paid again in the fine-tune) and ``scratch-3M``
(``scratch`` with S = 3M and its own 6M-step generalists; S = 2M for the others).
The rule, fixed before the numbers: the candidate whose label-given adaptive cook serves most
soups on average over the kitchens.
Per kitchen and training seed: the responses matched / wrong (per game, by the partner's class) and
the label-given adaptive cook over them, with the validation partners.

    python benchmarks/hidden_recipe.py --candidate scratch=LIB_A --candidate finetune=LIB_B \
        --candidate memory=LIB_C --candidate shaped=LIB_D --candidate scratch-3M=LIB_E --seed 0 --json benchmarks/results/hidden_recipe_validation.json

(each LIB made by ``mesh run hidden-train --out LIB --seed 0 --recipe NAME``). ``--family handover``
chooses the handover family's recipe the same way, on its kitchens
(``benchmarks/results/hidden_handover_recipe_validation.json``: ``scratch``, ``finetune`` and ``bc``,
the paper's IRL + PPO with each found strategy's BC model as partner, whose θ cosine between the two
strategies is kept per kitchen). A larger budget,
``scratch-6M`` (S = 6M, generalists 12M) against ``finetune``, is in
``benchmarks/results/hidden_recipe_validation_6M.json`` (``--candidate finetune=LIB_B
--candidate scratch-6M=LIB_F --json ...``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mesh.experiments.hidden import evaluation as ev
from mesh.experiments.hidden.family import FAMILIES
from mesh.experiments.hidden.irl import THETA
from mesh.experiments.hidden.play import play_cell
from mesh.paths import atomic_write_text


def measure(library: str, layout: str, seeds: tuple[int, ...], games: int) -> dict:
    cells = {n: ev.cell_dict(play_cell(layout, ev.maker(n, library), "validation", games, seeds))
             for n in ("hidden_br:0", "hidden_br:1", "hidden-adapt")}
    cells["matched"], cells["wrong"] = ev.matched_wrong(cells)
    out = {n: float(np.mean(cells[n]["soups"])) for n in ("matched", "wrong", "hidden-adapt")}
    theta = Path(library) / "train" / layout / f"{THETA}.json"
    if theta.is_file():  # a `--recipe bc` library: how far apart its strategies' IRL rewards point
        out["theta_cosine"] = float(json.loads(theta.read_text())["metrics"]["theta_cosine"][0][1])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidate", action="append", required=True, help="NAME=LIBRARY")
    ap.add_argument("--seed", type=int, action="append")
    ap.add_argument("--games", type=int, default=10)
    ap.add_argument("--json")
    ap.add_argument("--family", default="signal", choices=list(FAMILIES), help="the testbed family's kitchens")
    a = ap.parse_args()
    seeds = tuple(a.seed or [0])
    candidates = dict(c.split("=", 1) for c in a.candidate)
    out = {"split": "validation", "seeds": list(seeds), "games": a.games, "kitchens": {}}
    if a.family != "signal":
        out["family"] = a.family
    for layout in FAMILIES[a.family].layouts:
        out["kitchens"][layout] = {r: measure(lib, layout, seeds, a.games)
                                   for r, lib in candidates.items()}
        print(layout, json.dumps(out["kitchens"][layout]), flush=True)
    mean = {r: float(np.mean([k[r]["hidden-adapt"] for k in out["kitchens"].values()])) for r in candidates}
    out["chosen"] = max(mean, key=mean.get)
    out["adaptive_mean"] = mean
    print(f"chosen: {out['chosen']} (label-given adaptive cook, mean soups over kitchens: "
          + ", ".join(f"{r} {v:.2f}" for r, v in mean.items()) + ")")
    if a.json:
        atomic_write_text(a.json, json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
