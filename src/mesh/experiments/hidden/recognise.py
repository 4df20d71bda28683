"""MESH's recognition on the testbed's team data: HMM + K-means over the soups, as over the 2019 trials.

The games of :func:`mesh.experiments.hidden.data.team_games` are the teams; each game's sequence of
soup symbols (signal × ingredient × paid, :data:`mesh.experiments.hidden.data.SOUP_SYMBOLS`) goes
through the project's :class:`mesh.strategy.recogniser.StrategyRecogniser` unchanged: Baum–Welch over
the paper's hidden-state grid, Viterbi paths, K-means and the silhouette grid. The labels are read
only to score the clusters (ARI) and to name, per partner, the cluster most of its games fell in.
Games with fewer than :data:`MIN_SOUPS` soups say nothing of a strategy and are left out (counted).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from sklearn.metrics import adjusted_rand_score

from mesh.experiments.hidden.data import TeamGames
from mesh.experiments.hidden.family import family_of
from mesh.strategy.recogniser import StrategyRecogniser

MIN_SOUPS = 2  # the recogniser's shortest team sequence


@dataclass
class Recognition:
    """The clusters of one kitchen's team games."""

    layout: str
    n_hidden: int
    k: int
    silhouette: float
    labels: np.ndarray  # cluster per game
    ari: float  # against the partners' classes
    partner_cluster: dict[str, int]  # each partner's majority cluster
    grid: list[dict]
    left_out: int = 0  # games with fewer than MIN_SOUPS soups (no strategy to recognise; label -1)

    def members(self, cluster: int) -> list[str]:
        """The partners whose games fell mostly in ``cluster``."""
        return sorted(p for p, c in self.partner_cluster.items() if c == cluster)

    def to_dict(self) -> dict:
        return {"layout": self.layout, "n_hidden": self.n_hidden, "k": self.k, "silhouette": self.silhouette,
                "ari": self.ari, "partner_cluster": self.partner_cluster, "labels": self.labels.tolist(),
                "grid": self.grid, "left_out": self.left_out}


def recognise(games: TeamGames, random_state: int = 0) -> Recognition:
    """Fit the recogniser to ``games``' soup sequences; score its clusters against the classes."""
    seqs = games.sequences()
    kept = [i for i, s in enumerate(seqs.values()) if len(s) >= MIN_SOUPS]
    names = list(seqs)
    rec = StrategyRecogniser(n_features=len(family_of(games.layout).symbols), random_state=random_state).fit(
        {names[i]: seqs[names[i]] for i in kept})
    labels = np.full(len(names), -1, np.int64)
    labels[kept] = np.asarray(rec.labels_, np.int64)
    by_partner: dict[str, Counter] = {}
    for p, c in zip(games.partners, labels, strict=True):
        if c >= 0:
            by_partner.setdefault(p, Counter())[int(c)] += 1
    majority = {p: min(cnt.items(), key=lambda kv: (-kv[1], kv[0]))[0] for p, cnt in by_partner.items()}
    ari = float(adjusted_rand_score(games.labels[kept], labels[kept]))
    return Recognition(games.layout, int(rec.n_hidden_), int(rec.k_), float(rec.silhouette_), labels, ari, majority,
                       list(rec.grid_), len(names) - len(kept))


__all__ = ["Recognition", "recognise"]
