"""K-means (Lloyd) in exact integer arithmetic, so that its result cannot depend on the CPU.

scikit-learn's ``KMeans`` computes point–centre distances with BLAS (``‖c‖² − 2 x·c``); which OpenBLAS
kernel the CPU selects (SkylakeX, Haswell, …) changes their last bits, and on these features exact
ties are common (paths of hidden-state numbers: small integers), so the kernel decided which cluster a
tied team joined and which partition won. No library offers K-means without floating-point
rounding, hence this hand-written Lloyd loop. It follows scikit-learn 1.9's ``lloyd`` algorithm rule
for rule (strict convergence when no label changes, else the centre-shift tolerance, one last
assignment step, the same empty-cluster relocation) but keeps every centre as an integer sum over a
count and compares distances exactly; where points are exactly tied, the K-means objective decides
(:func:`lloyd`). Its starts come from scikit-learn's ``kmeans_plusplus``, which is exact on integer
features (it only adds and multiplies data points).

Features that are not integers (``occupancy``: shares of time) are first put on the grid of multiples of
``2**-FEATURE_BITS`` (:func:`integer_grid`).
"""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
from sklearn.cluster import kmeans_plusplus

FEATURE_BITS = 20  # non-integer features are rounded to multiples of 2**-20 (~1e-6)
MAX_ITER = 300  # scikit-learn's default
TOL = 1e-4  # scikit-learn's default: relative to the mean feature variance
_NEAR = 1e-9  # float distances this close (relative) are compared exactly
_INT64_SAFE = 2**62
MAX_TIE_PATHS = 64  # tie-break paths followed per K-means start (see lloyd)


def integer_grid(features: np.ndarray) -> np.ndarray:
    """``features`` as integers: unchanged when already integral, else scaled by ``2**FEATURE_BITS`` and
    rounded. K-means partitions and silhouettes are invariant to the common scale."""
    x = np.asarray(features, dtype=np.float64)
    if not np.all(np.isfinite(x)):
        raise ValueError("features must be finite")
    if np.array_equal(x, np.rint(x)):
        return x.astype(np.int64)
    return np.rint(x * 2.0**FEATURE_BITS).astype(np.int64)


def _exact_dtype(X: np.ndarray) -> type | np.dtype:
    """int64 when every intermediate fits, else Python integers (object arrays: slow but exact)."""
    n, d = X.shape
    m = int(np.abs(X).max()) if X.size else 0
    bound = (2 * n * max(m, 1)) ** 2 * max(d, 1)
    return np.int64 if bound < _INT64_SAFE else object


class _Centres:
    """Centre j is ``sums[j] / counts[j]``; an empty cluster's centre is the data mean (scikit-learn
    centres the data first, and an empty cluster that is not relocated keeps the zero vector)."""

    def __init__(self, sums: np.ndarray, counts: np.ndarray, X: np.ndarray):
        empty = counts == 0
        if empty.any():
            sums, counts = sums.copy(), counts.copy()
            sums[empty] = X.sum(axis=0)
            counts[empty] = len(X)
        self.sums, self.counts = sums, counts

    def numerators(self, X: np.ndarray) -> np.ndarray:
        """``‖counts[j]·x_i − sums[j]‖²`` for every point i and centre j (so distance² = this / counts²)."""
        diff = self.counts[None, :, None] * X[:, None, :] - self.sums[None, :, :]
        return (diff * diff).sum(axis=2)

    def exact(self, num, j: int) -> Fraction:
        """The exact squared distance of a numerator of centre ``j``."""
        return Fraction(int(num), int(self.counts[j]) ** 2)


def _assign(X: np.ndarray, centres: _Centres) -> tuple[np.ndarray, np.ndarray, dict[int, list[int]]]:
    """The nearest centre of every point (ties: the lowest index), the distance numerators, and for
    each point exactly equidistant from several nearest centres, those centres."""
    num = centres.numerators(X)
    approx = num.astype(np.float64) / centres.counts.astype(np.float64) ** 2
    labels = approx.argmin(axis=1)
    lowest = approx[np.arange(len(X)), labels]
    close = approx <= lowest[:, None] * (1 + _NEAR)
    ties: dict[int, list[int]] = {}
    for i in np.flatnonzero(close.sum(axis=1) > 1):  # near ties: decide in exact rationals
        exact = {int(j): centres.exact(num[i, j], j) for j in np.flatnonzero(close[i])}
        best = min(exact.values())
        nearest = sorted(j for j, v in exact.items() if v == best)
        labels[i] = nearest[0]
        if len(nearest) > 1:
            ties[int(i)] = nearest
    return labels.astype(np.int64), num, ties


def _update(X: np.ndarray, labels: np.ndarray, k: int, old: _Centres, num: np.ndarray) -> _Centres:
    """Cluster sums and counts; empty clusters take the points farthest from their centres
    (scikit-learn's relocation; ties among equally far points: the lowest index)."""
    sums = np.zeros((k, X.shape[1]), dtype=X.dtype)
    np.add.at(sums, labels, X)
    counts = np.bincount(labels, minlength=k).astype(X.dtype)
    empty = np.flatnonzero(counts == 0)
    if len(empty):
        own = [old.exact(num[i, labels[i]], labels[i]) for i in range(len(X))]
        if max(own) > 0:
            far = sorted(range(len(X)), key=lambda i: (-own[i], i))[: len(empty)]
            for j, i in zip(empty, far, strict=True):
                sums[labels[i]] -= X[i]
                counts[labels[i]] -= 1
                sums[j], counts[j] = X[i], 1
    return _Centres(sums, counts, X)


def _shift(new: _Centres, old: _Centres) -> Fraction:
    """Σ_j ‖new_j − old_j‖², exactly."""
    total = Fraction(0)
    for j in range(len(new.counts)):
        a, b = int(new.counts[j]), int(old.counts[j])
        diff = b * new.sums[j].astype(object) - a * old.sums[j].astype(object)  # may exceed int64
        total += Fraction(int((diff * diff).sum()), (a * b) ** 2)
    return total


def _tolerance(X: np.ndarray, tol: float) -> Fraction:
    """scikit-learn's tolerance, ``tol`` × the mean feature variance, as an exact rational."""
    n, d = X.shape
    s, s2 = X.sum(axis=0), (X * X).sum(axis=0)
    var_sum = sum(Fraction(int(n * b - a * a), n * n) for a, b in zip(s, s2, strict=True))
    return Fraction(tol) * var_sum / d


def lloyd(X: np.ndarray, start: np.ndarray, max_iter: int = MAX_ITER, tol: float = TOL,
          max_paths: int = MAX_TIE_PATHS) -> np.ndarray:
    """Lloyd's iterations from the data points ``start`` (indices) on integer features ``X``.

    The tie rule: when points are exactly equidistant from several nearest centres, every assignment
    of them is followed (at most ``max_paths`` paths per start; past that, the lowest index), and the
    final partition with the lowest exact inertia is returned (equal inertias: the path found first,
    lowest indices first). A floating-point K-means breaks such ties by rounding noise, so that which
    local optimum it reaches depends on the CPU; here the objective decides.
    """
    X = X.astype(_exact_dtype(X))
    k = len(start)
    limit = _tolerance(X, tol)
    stack = [(_Centres(X[start].copy(), np.ones(k, dtype=X.dtype), X), np.full(len(X), -1), 0, None)]
    paths, finals = 1, []
    while stack:
        centres, labels_old, it, labels = stack.pop()
        strict = False
        while it < max_iter:
            if labels is None:
                labels, num, ties = _assign(X, centres)
                n_options = math.prod(len(v) for v in ties.values())  # Python ints: no overflow
                if n_options > 1 and paths + n_options - 1 <= max_paths:
                    paths += n_options - 1
                    for choice in list(itertools.product(*ties.values()))[1:]:
                        other = labels.copy()
                        other[list(ties)] = choice
                        stack.append((centres, labels_old, it, other))
            else:
                num = centres.numerators(X)
            new = _update(X, labels, k, centres, num)
            shift = _shift(new, centres)
            centres, it = new, it + 1
            if np.array_equal(labels, labels_old):
                strict = True
                break
            if shift <= limit:
                break
            labels_old, labels = labels, None
        if not strict:
            labels = _assign(X, centres)[0]  # scikit-learn's last assignment step
        finals.append(labels)
    return min(finals, key=lambda lab: partition_inertia(X, lab))


def kmeans_runs(X: np.ndarray, k: int, seed: int, n_init: int) -> list[np.ndarray]:
    """``n_init`` exact Lloyd runs from k-means++ starts drawn one after another from one
    ``RandomState(seed)`` (the stream scikit-learn's own ``n_init`` loop uses)."""
    stream = np.random.RandomState(int(seed))
    as_float = X.astype(np.float64)
    runs = []
    for _ in range(n_init):
        _, start = kmeans_plusplus(as_float, k, random_state=stream)
        runs.append(lloyd(X, start))
    return runs


def partition_inertia(X: np.ndarray, labels: np.ndarray) -> Fraction:
    """Within-cluster sum of squared distances to the cluster means, exactly (integer features)."""
    X = X.astype(_exact_dtype(X))
    total = Fraction(0)
    for c in np.unique(labels):
        part = X[labels == c]
        s = part.sum(axis=0)
        total += Fraction(int((part * part).sum())) - Fraction(int((s * s).sum()), len(part))
    return total
