"""K-means over team features and the silhouette score of a clustering, both independent of the CPU.

K-means is deterministic and exact here (:mod:`mesh.strategy.exact_kmeans`): ``KMEANS_N_INIT`` k-means++
starts drawn one after another from one ``numpy.random.RandomState`` seeded with the fit's seed (the
stream scikit-learn's own ``n_init`` loop uses), Lloyd's iterations in integer arithmetic, and the run
kept chosen by :func:`pick_restart`'s rule on exact inertias. Silhouettes are computed from pairwise
distances without BLAS, so no BLAS kernel or thread count enters a decision or a score.

K-means on these features has many local optima (16 teams in ~100 dimensions): a different team
order or another seed often gives another partition. The fit is therefore reproducible for the
same input order, seed and software, which ``mesh strategies verify`` checks against what is
committed; it is not a global optimum.
"""

from __future__ import annotations

import numpy as np
from sklearn.metrics import silhouette_score

from mesh.strategy.exact_kmeans import integer_grid, kmeans_runs, partition_inertia

KMEANS_N_INIT = 10


def pick_restart(features: np.ndarray, candidates: list[np.ndarray]) -> np.ndarray:
    """The tie rule: the lowest exact inertia; among equal ones, the lexicographically smallest
    canonical label vector (:func:`canonical_labels`)."""
    grid = integer_grid(features)
    best_key, best = None, None
    for labels in candidates:
        canon = canonical_labels(labels)
        key = (partition_inertia(grid, canon), tuple(canon.tolist()))
        if best_key is None or key < best_key:
            best_key, best = key, canon
    assert best is not None
    return best


def kmeans_labels(features: np.ndarray, k: int, seed: int, n_init: int = KMEANS_N_INIT) -> np.ndarray:
    """K-means labels: ``n_init`` exact Lloyd runs from k-means++ starts seeded with ``seed``, the best
    by :func:`pick_restart`.

    Labels come back canonical (largest cluster 0; see :func:`canonical_labels`).
    """
    grid = integer_grid(features)
    return pick_restart(features, kmeans_runs(grid, k, seed, n_init))


def silhouette(features: np.ndarray, labels: np.ndarray, k: int) -> float | None:
    """Silhouette score, or ``None`` when K-means could not form ``k`` distinct clusters.

    That happens when fewer than ``k`` teams have distinct features; such a grid cell is left empty
    (``null`` in JSON) rather than scored as a smaller K.
    """
    if len(np.unique(labels)) < k or k < 2 or k >= len(labels):
        return None
    return float(silhouette_score(pairwise_distances(features), labels, metric="precomputed"))


def pairwise_distances(features: np.ndarray) -> np.ndarray:
    """Euclidean distances between all teams by numpy differences, not BLAS products, so they are the
    same on every CPU (and exact, before the square root, on integer features)."""
    x = np.asarray(features, dtype=np.float64)
    out = np.empty((len(x), len(x)))
    for i, row in enumerate(x):  # one row at a time: memory O(teams × features)
        diff = x - row
        out[i] = (diff * diff).sum(axis=1)
    return np.sqrt(out)


def canonical_labels(labels: np.ndarray) -> np.ndarray:
    """Renumber clusters: largest first, ties by the first team in it; so strategy 0 is the biggest."""
    values, counts = np.unique(labels, return_counts=True)
    first = {v: int(np.argmax(labels == v)) for v in values}
    order = sorted(values, key=lambda v: (-counts[list(values).index(v)], first[v]))
    remap = {old: new for new, old in enumerate(order)}
    return np.array([remap[v] for v in labels], dtype=np.int64)
