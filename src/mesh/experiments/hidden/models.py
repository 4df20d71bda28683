"""MESH from data on the testbed: the strategies found in team games and a BC human model per strategy.

:func:`build` plays the *training* partners with the convention-blind teammate
(:func:`mesh.experiments.hidden.data.team_games`), recognises strategies in the soups
(:func:`mesh.experiments.hidden.recognise.recognise`), fits one behaviour-cloned model of the seer
per strategy on the games of that cluster (its features include the order the seer saw), and
names the response each strategy's cook plays: the PPO response trained against that cluster's
partners. Where a cluster's partners are exactly one class's training partners, that training job
*is* ``hidden_br_<c>``'s (same partners, recipe and seed: the same policy), so it is reused and
the file says so; otherwise the cluster needs its own response (``hidden_cluster_<j>``, trained by
``mesh run hidden-train``). Files in ``<out>/train/<layout>/``: ``hidden_recognition.json``,
``hidden_bc_<j>.pt`` with manifests.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mesh.experiments.hidden.family import family_of
from mesh.experiments.hidden.recognise import Recognition, recognise
from mesh.learn.bc import BCConfig, fit_bc
from mesh.paths import atomic_write_text
from mesh.policies import artifacts
from mesh.policies.bc import BCPolicy

RECOGNITION = "hidden_recognition"
BC = "hidden_bc_{j}"
CLUSTER_RESPONSE = "hidden_cluster_{j}"
DATA_GAMES = 10  # games per training partner
DATA_SEED = 0


def response_names(rec: Recognition) -> list[str]:
    """Per cluster, the response its cook plays (see the module docstring)."""
    fam = family_of(rec.layout)
    by_class = {c: sorted(s.name for s in fam.styles_of("train") if s.label == c) for c in range(len(fam.classes))}
    out = []
    for j in range(rec.k):
        same = [c for c, names in by_class.items() if names == rec.members(j)]
        out.append(f"hidden_br_{same[0]}" if same else CLUSTER_RESPONSE.format(j=j))
    return out


def build(layout: str, root: Path, command: str, bc_config: BCConfig | None = None) -> dict:
    """Recognition and BC models of ``layout`` into the library ``root``; returns the recognition record."""
    fam = family_of(layout)
    games = fam.team_games(layout, "train", DATA_GAMES, seed=DATA_SEED)
    rec = recognise(games)
    cfg = bc_config or BCConfig(seed=0)
    folder = Path(root) / "train" / layout
    folder.mkdir(parents=True, exist_ok=True)
    fits = []
    for j in range(rec.k):
        games_j = np.flatnonzero(rec.labels == j)
        rows = np.isin(games.game, games_j)
        policy, info = fit_bc(games.obs[rows].astype(np.float32), games.actions[rows], cfg)
        name = BC.format(j=j)
        policy.save(folder / f"{name}.pt")
        metrics = {"samples": int(rows.sum()), "games": int(games_j.size), "val_loss": float(info.val_loss),
                   "val_accuracy": float(info.val_accuracy)}
        artifacts.write_manifest(folder / f"{name}.json", command, cfg.seed, metrics, vars(cfg),
                                 kind="hidden-order BC human model", layout=layout, protocol="train", name=name,
                                 cluster=j, partners=rec.members(j))
        fits.append(metrics)
    record = {**rec.to_dict(), "symbols": list(fam.symbols), "data": {"split": "train", "games_per_partner": DATA_GAMES,
              "seed": DATA_SEED, "teammate": f"{fam.cook_tag}:coin"}, "responses": response_names(rec), "bc": fits,
              "command": command}
    atomic_write_text(folder / f"{RECOGNITION}.json", json.dumps(record, indent=1) + "\n")
    return record


def load_models(layout: str, library: artifacts.Library = None) -> tuple[dict, list[BCPolicy]]:
    """The recognition record and the per-strategy BC models of ``layout``."""
    cmd = f"mesh run hidden-train --out DIR --layout {layout} --name hidden_models"
    path = artifacts.require(artifacts.artifact_path("train", layout, RECOGNITION, ".json", library=library),
                             RECOGNITION, layout, "train", cmd)
    record = json.loads(Path(path).read_text())
    models = []
    for j in range(int(record["k"])):
        name = BC.format(j=j)
        p = artifacts.require(artifacts.artifact_path("train", layout, name, library=library), name, layout, "train", cmd)
        models.append(BCPolicy.load(p))
    return record, models


__all__ = ["build", "load_models", "response_names", "RECOGNITION", "BC", "CLUSTER_RESPONSE"]
