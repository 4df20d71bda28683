"""K-means over team features and the silhouette score of a clustering."""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning
from sklearn.metrics import silhouette_score

KMEANS_N_INIT = 10


def kmeans_labels(features: np.ndarray, k: int, seed: int) -> np.ndarray:
    """K-means labels (``n_init`` = 10 starts, fixed ``seed``)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # duplicate points: handled by the caller
        km = KMeans(n_clusters=k, n_init=KMEANS_N_INIT, random_state=seed)
        return km.fit_predict(features).astype(np.int64)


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
