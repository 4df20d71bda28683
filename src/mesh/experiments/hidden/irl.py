"""MaxEnt IRL on the testbed's team games: a reward θ_j over the paper's 6 event features per found strategy.

The 2019 pipeline's recipe (:func:`mesh.learn.irl.fit_strategy_rewards`) on the data MESH from data
recognised its strategies in (:func:`mesh.experiments.hidden.models.build`): the same team games (the
training partners with the convention-blind cook, replayed from the recognition record's data settings),
each cut into segments of ``segment_len`` steps whose features are the team's event counts
(:attr:`mesh.experiments.hidden.data.TeamGames.features`; on the signal kitchens an ingredient counts
only where it is the ordered one, as the training reward reads the events). Strategy j's demonstrations
are the segments of the games recognised as j (those its BC model was fitted on); the partition
function's sample set is every game of the kitchen, as the 2019 pipeline's is every team of the layout.
No BC+BC rollouts join the sample set (``rollout_games`` 0): the BC models are of the partner only,
there is no model of the cook to pair them with. File: ``<out>/train/<layout>/hidden_irl_theta.json``
(θ per strategy, the games and partners each came from, the recognition file it read, the command).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from mesh.errors import MeshError
from mesh.experiments.hidden.data import TeamGames
from mesh.experiments.hidden.family import family_of
from mesh.experiments.hidden.models import RECOGNITION
from mesh.learn.irl import IRLConfig, maxent_irl
from mesh.learn.irl_features import FEATURE_NAMES, segment_features
from mesh.policies import artifacts

THETA = "hidden_irl_theta"
IRL_CONFIG = IRLConfig(rollout_games=0)  # the library's IRL settings; no rollouts (module docstring)


def fit(games: TeamGames, labels: np.ndarray, k: int, config: IRLConfig = IRL_CONFIG) -> dict:
    """θ_j for every strategy j < ``k`` from ``games`` (``labels``: the cluster of each game, -1 none)
    and what each came from: ``{"theta": {"j": [6]}, "per_strategy": {...}, "theta_cosine", ...}``."""
    if games.features is None:
        raise MeshError("these team games carry no IRL features; make them with the family's team_games.")
    labels = np.asarray(labels, np.int64)
    if labels.shape != (games.features.shape[0],):
        raise MeshError(f"{labels.size} cluster labels for {games.features.shape[0]} team games.")
    segs = [segment_features(g, config.segment_len) for g in games.features]
    samples = np.concatenate(segs)
    thetas, infos = {}, {}
    for j in range(int(k)):
        rows = np.flatnonzero(labels == j)
        if rows.size == 0:
            continue
        demo = np.concatenate([segs[i] for i in rows])
        theta, info = maxent_irl(demo, samples, None, config.l2, config.max_iter)
        thetas[str(j)] = theta.tolist()
        info.update(games=rows.tolist(), partners=sorted({games.partners[i] for i in rows}),
                    n_demo_segments=int(len(demo)), demo_mean_features=demo.mean(axis=0).tolist())
        infos[str(j)] = info
    units = {j: (np.asarray(v) / (np.linalg.norm(v) or 1.0)).tolist() for j, v in thetas.items()}
    cosine = [[float(np.dot(units[a], units[b])) for b in units] for a in units]
    return {"features": list(FEATURE_NAMES), "theta": thetas, "theta_unit": units, "theta_cosine": cosine,
            "per_strategy": infos, "n_sample_segments": int(len(samples)),
            "sample_mean_features": samples.mean(axis=0).tolist()}


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def build(layout: str, root: Path, command: str, config: IRLConfig = IRL_CONFIG) -> dict:
    """θ of every strategy of ``layout`` recognised in the library ``root``, written beside its BC models."""
    folder = Path(root) / "train" / layout
    rec_path = folder / f"{RECOGNITION}.json"
    if not rec_path.is_file():
        raise MeshError(f"IRL needs the strategies found in {layout}'s team games, which are not in {root}; "
                        f"fit them first (mesh run hidden-train --out {root} --layout {layout} --name hidden_models).")
    record = json.loads(rec_path.read_text())
    data = record["data"]
    games = family_of(layout).team_games(layout, data["split"], int(data["games_per_partner"]), seed=int(data["seed"]))
    if len(games.partners) != len(record["labels"]):
        raise MeshError(f"{rec_path} labels {len(record['labels'])} games, the replayed team data holds "
                        f"{len(games.partners)}; refit the strategies (--name hidden_models).")
    doc = fit(games, np.asarray(record["labels"]), int(record["k"]), config)
    metrics = {k: doc.pop(k) for k in ("theta_cosine", "per_strategy", "n_sample_segments", "sample_mean_features")}
    artifacts.write_manifest(folder / f"{THETA}.json", command, config.seed, metrics, asdict(config),
                             kind="hidden-order IRL", layout=layout, protocol="train", name=THETA,
                             recognition=f"{RECOGNITION}.json", recognition_sha256=_sha256(rec_path),
                             data=data, **doc)
    return load(layout, root)


def load(layout: str, root: Path) -> dict | None:
    """The θ file of ``layout`` in ``root``, or None when there is none."""
    path = Path(root) / "train" / layout / f"{THETA}.json"
    return artifacts.read_manifest(path) if path.is_file() else None


def current(layout: str, root: Path, config: IRLConfig = IRL_CONFIG) -> dict | None:
    """The θ file when it was fitted with ``config`` on the recognition now in ``root``, else None."""
    doc = load(layout, root)
    rec_path = Path(root) / "train" / layout / f"{RECOGNITION}.json"
    if doc is None or not rec_path.is_file():
        return None
    fresh = doc.get("recognition_sha256") == _sha256(rec_path) and doc.get("config") == asdict(config)
    return doc if fresh else None


def ensure(layout: str, root: Path, command: str, config: IRLConfig = IRL_CONFIG) -> tuple[dict, bool]:
    """The current θ file of ``layout`` (fitted now when absent or made on other strategies); (doc, fitted)."""
    doc = current(layout, root, config)
    return (doc, False) if doc is not None else (build(layout, root, command, config), True)


def theta_sha256(theta) -> str:
    """The hash of one strategy's θ (as a job key reads it)."""
    return hashlib.sha256(json.dumps([float(v) for v in theta]).encode()).hexdigest()


__all__ = ["THETA", "IRL_CONFIG", "fit", "build", "load", "current", "ensure", "theta_sha256"]
