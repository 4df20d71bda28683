"""K-means over team features and the silhouette score of a clustering.

K-means is deterministic here: ``KMEANS_N_INIT`` one-start scikit-learn ``KMeans`` runs (k-means++
starts, Lloyd iterations) draw their starts one after another from one ``numpy.random.RandomState``
seeded with the fit's seed, which is the stream scikit-learn's own ``n_init`` loop uses, and the run
kept is chosen by :func:`pick_restart`'s documented rule instead of scikit-learn's "first strictly
lowest inertia" (so last-bit differences in the inertia cannot decide between equal partitions).

K-means on these features has many local optima (16 teams in ~100 dimensions): a different team
order or another seed often gives another partition. The fit is therefore reproducible for the
same input order, seed and software, which ``mesh strategies verify`` checks against what is
committed; it is not a global optimum.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning
from sklearn.metrics import silhouette_score

KMEANS_N_INIT = 10
# Inertias are compared after rounding to this many significant digits, so that last-bit floating
# point differences (summation order, SIMD width) cannot change which restart wins.
INERTIA_DIGITS = 9


def partition_inertia(features: np.ndarray, labels: np.ndarray) -> float:
    """Within-cluster sum of squared distances to the cluster means, recomputed from the labels."""
    total = 0.0
    for c in np.unique(labels):
        part = features[labels == c]
        total += float(((part - part.mean(axis=0)) ** 2).sum())
    return total


def _round_sig(x: float, digits: int = INERTIA_DIGITS) -> float:
    return float(f"{x:.{digits - 1}e}")


def pick_restart(features: np.ndarray, candidates: list[np.ndarray]) -> np.ndarray:
    """The tie rule: the lowest inertia (rounded to ``INERTIA_DIGITS`` significant digits); among
    equal ones, the lexicographically smallest canonical label vector (:func:`canonical_labels`)."""
    best_key, best = None, None
    for labels in candidates:
        canon = canonical_labels(labels)
        key = (_round_sig(partition_inertia(features, canon)), tuple(canon.tolist()))
        if best_key is None or key < best_key:
            best_key, best = key, canon
    assert best is not None
    return best


def kmeans_labels(features: np.ndarray, k: int, seed: int, n_init: int = KMEANS_N_INIT) -> np.ndarray:
    """K-means labels: ``n_init`` one-start k-means++ runs from one stream seeded with ``seed``, the best
    by :func:`pick_restart`.

    Labels come back canonical (largest cluster 0; see :func:`canonical_labels`).
    """
    features = np.ascontiguousarray(features, dtype=np.float64)
    runs = []
    stream = np.random.RandomState(int(seed))  # shared: each run draws its start after the previous one's
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # duplicate points: handled by the caller
        for _ in range(n_init):
            km = KMeans(n_clusters=k, n_init=1, init="k-means++", algorithm="lloyd", random_state=stream)
            runs.append(km.fit_predict(features).astype(np.int64))
    return pick_restart(features, runs)


def silhouette(features: np.ndarray, labels: np.ndarray, k: int) -> float | None:
    """Silhouette score, or ``None`` when K-means could not form ``k`` distinct clusters.

    That happens when fewer than ``k`` teams have distinct features; such a grid cell is left empty
    (``null`` in JSON) rather than scored as a smaller K.
    """
    if len(np.unique(labels)) < k or k < 2 or k >= len(labels):
        return None
    return float(silhouette_score(features, labels))


def canonical_labels(labels: np.ndarray) -> np.ndarray:
    """Renumber clusters: largest first, ties by the first team in it; so strategy 0 is the biggest."""
    values, counts = np.unique(labels, return_counts=True)
    first = {v: int(np.argmax(labels == v)) for v in values}
    order = sorted(values, key=lambda v: (-counts[list(values).index(v)], first[v]))
    remap = {old: new for new, old in enumerate(order)}
    return np.array([remap[v] for v in labels], dtype=np.int64)
