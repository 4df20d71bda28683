"""The strategy recogniser: HMM → Viterbi → trimmed representation → K-means, over an (N, K) grid.

Shaped like a scikit-learn clusterer: ``StrategyRecogniser(...).fit(X)`` sets ``labels_`` (one
strategy per team), ``n_hidden_``, ``k_``, ``silhouette_`` and ``grid_``. The HMM of each N is fitted
once and its Viterbi paths are reused for every K and every representation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator, ClusterMixin
from sklearn.metrics import adjusted_rand_score
from threadpoolctl import threadpool_limits

from mesh.strategy.alphabet import Alphabet
from mesh.strategy.clustering import canonical_labels, kmeans_labels, silhouette
from mesh.strategy.errors import StrategyError
from mesh.strategy.hmm import (
    DEFAULT_MAX_ITER,
    DEFAULT_RESTARTS,
    DEFAULT_SCREEN_ITER,
    DEFAULT_TOL_PER_SYMBOL,
    HMMFit,
    fit_hmm,
    viterbi_paths,
)
from mesh.strategy.representations import DEFAULT_REPRESENTATION, REPRESENTATIONS, common_length, represent
from mesh.strategy.sequences import TeamSequences

PAPER_N_GRID: tuple[int, ...] = (2, 3, 4, 5, 6)
MAX_K = 6
STABILITY_SEEDS = 10
SILHOUETTE_DECIMALS = 6  # silhouettes are saved, compared and selected at this precision


def default_k_grid(n_teams: int) -> tuple[int, ...]:
    """The paper's K grid: 2 … min(6, teams − 1)."""
    return tuple(range(2, min(MAX_K, n_teams - 1) + 1))


def stability_seeds(random_state: int, n: int = STABILITY_SEEDS) -> list[int]:
    """The seeds of the stability refits, derived from (and distinct from) ``random_state``."""
    return [int(random_state) + 1000 + i for i in range(n)]


@dataclass
class Selection:
    """The best grid cell of one representation."""

    representation: str
    n_hidden: int
    k: int
    silhouette: float
    labels: np.ndarray
    grid: list[dict]

    @property
    def sizes(self) -> list[int]:
        """Teams per strategy (strategy 0 first)."""
        return np.bincount(self.labels, minlength=self.k).tolist()


class StrategyRecogniser(ClusterMixin, BaseEstimator):
    """Recognise team strategies from subtask sequences (MESH §IV-A).

    Parameters
    ----------
    n_hidden_grid: numbers of hidden states N to try (paper: 2 … 6).
    k_grid: numbers of strategies K to try; ``None`` means 2 … min(6, teams − 1).
    representation: features clustered to choose the strategies (see
        :mod:`mesh.strategy.representations`); the others in ``compare`` are scored and reported.
    n_restarts, max_iter, tol_per_symbol, screen_iter: Baum–Welch settings (best log-likelihood
        kept; see :func:`mesh.strategy.hmm.fit_hmm`).
    random_state: the one seed all others (restarts, K-means) derive from.
    n_features: alphabet size; needed only when ``X`` is plain lists of symbols.
    on_identical: what a representation under which every team looks the same (no (N, K) pair
        gives two distinct strategies) does: ``"raise"`` (a StrategyError: fitting a library needs
        strategies) or ``"one_cluster"`` (every team in strategy 0, K = 1, silhouette NaN: what an
        evaluation against known labels scores, ARI 0).
    """

    def __init__(
        self,
        n_hidden_grid: Sequence[int] = PAPER_N_GRID,
        k_grid: Sequence[int] | None = None,
        representation: str = DEFAULT_REPRESENTATION,
        compare: Sequence[str] = ("state_index", "onehot", "occupancy"),
        n_restarts: int = DEFAULT_RESTARTS,
        max_iter: int = DEFAULT_MAX_ITER,
        tol_per_symbol: float = DEFAULT_TOL_PER_SYMBOL,
        screen_iter: int | None = DEFAULT_SCREEN_ITER,
        random_state: int = 0,
        n_features: int | None = None,
        on_identical: str = "raise",
    ) -> None:
        self.n_hidden_grid = n_hidden_grid
        self.k_grid = k_grid
        self.representation = representation
        self.compare = compare
        self.n_restarts = n_restarts
        self.max_iter = max_iter
        self.tol_per_symbol = tol_per_symbol
        self.screen_iter = screen_iter
        self.random_state = random_state
        self.n_features = n_features
        self.on_identical = on_identical

    # -- input -------------------------------------------------------------------------------
    def _coerce(self, X) -> TeamSequences:
        if isinstance(X, TeamSequences):
            return X
        if isinstance(X, Mapping):
            mapping = dict(X)
        else:
            mapping = {str(i): s for i, s in enumerate(X)}
        n_features = self.n_features
        if n_features is None:
            if not mapping or all(len(s) == 0 for s in mapping.values()):
                raise StrategyError("There are no team sequences to recognise strategies of.")
            n_features = int(max(int(np.max(s)) for s in mapping.values() if len(s))) + 1
        alphabet = Alphabet(players=(0,), subtasks=tuple(str(i) for i in range(n_features)))
        return TeamSequences.from_mapping(mapping, alphabet, min_length=2)

    def _check_grid(self, n_teams: int) -> tuple[list[int], list[int]]:
        if self.representation not in REPRESENTATIONS:
            raise StrategyError(
                f"Unknown representation {self.representation!r}: choose one of {', '.join(REPRESENTATIONS)}."
            )
        if n_teams < 3:
            raise StrategyError(
                f"There are {n_teams} teams but at least 3 are needed: K-means with K ≥ 2 strategies "
                "and a silhouette score need more teams than clusters."
            )
        n_grid = sorted({int(n) for n in self.n_hidden_grid})
        if not n_grid or n_grid[0] < 1:
            raise StrategyError(f"The hidden-state grid {list(self.n_hidden_grid)} must hold positive integers.")
        k_grid = sorted({int(k) for k in (self.k_grid or default_k_grid(n_teams))})
        if k_grid[0] < 2:
            raise StrategyError(f"K = {k_grid[0]} is not a clustering: the K grid must start at 2 or more.")
        if k_grid[-1] >= n_teams:
            raise StrategyError(
                f"Cannot split {n_teams} teams into {k_grid[-1]} strategies: K must be fewer than the number of teams."
            )
        return n_grid, k_grid

    # -- fitting -----------------------------------------------------------------------------
    def fit(self, X, y=None) -> StrategyRecogniser:
        """Fit HMMs over the N grid, cluster over the K grid, keep the best silhouette.

        Runs single-threaded: on tiny problems BLAS/OpenMP thread pools cost far more than they
        give (K-means is ~15× faster with one thread on 15 teams).
        """
        with threadpool_limits(1):
            return self._fit(X)

    def _fit(self, X) -> StrategyRecogniser:
        if self.on_identical not in ("raise", "one_cluster"):
            raise StrategyError(f"on_identical must be 'raise' or 'one_cluster', got {self.on_identical!r}.")
        data = self._coerce(X)
        n_grid, k_grid = self._check_grid(len(data))
        n_features = data.alphabet.size
        self.teams_ = list(data.teams)
        self.alphabet_ = data.alphabet
        self.fits_: dict[int, HMMFit] = {}
        self.paths_: dict[int, list[np.ndarray]] = {}
        for n in n_grid:
            fit = fit_hmm(data.symbols, n, n_features, self.random_state, self.n_restarts,
                          self.max_iter, self.tol_per_symbol, self.screen_iter)
            self.fits_[n] = fit
            self.paths_[n] = viterbi_paths(fit.model, data.symbols)
        self.trim_length_ = common_length(data.symbols)
        reps = [self.representation] + [r for r in self.compare if r != self.representation]
        self.selections_: dict[str, Selection] = {r: self._grid_search(r, n_grid, k_grid) for r in reps}
        best = self.selections_[self.representation]
        self.n_hidden_, self.k_, self.silhouette_ = best.n_hidden, best.k, best.silhouette
        self.labels_, self.grid_ = best.labels, best.grid
        self.features_ = represent(self.representation, self.paths_[self.n_hidden_], self.n_hidden_)
        return self

    def _grid_search(self, rep: str, n_grid: list[int], k_grid: list[int]) -> Selection:
        """The selection rule: the highest silhouette rounded to ``SILHOUETTE_DECIMALS`` (the precision
        saved and compared); among equal ones, the smallest N, then the smallest K."""
        grid, best = [], None
        for n in n_grid:
            feats = represent(rep, self.paths_[n], n)
            for k in k_grid:
                labels = kmeans_labels(feats, k, self.random_state)
                score = silhouette(feats, labels, k)
                rounded = None if score is None else round(score, SILHOUETTE_DECIMALS)
                grid.append({"n_hidden": n, "k": k, "silhouette": rounded})
                if rounded is not None and (best is None or rounded > round(best[0], SILHOUETTE_DECIMALS)):
                    best = (score, n, k, labels)
        if best is None and self.on_identical == "one_cluster":
            return Selection(rep, n_grid[0], 1, float("nan"), np.zeros(len(self.paths_[n_grid[0]]), int), grid)
        if best is None:
            raise StrategyError(
                f"No (N, K) pair gives {rep} features with at least two distinct strategies: "
                "the teams' hidden-state sequences are identical."
            )
        score, n, k, labels = best
        return Selection(rep, n, k, float(score), canonical_labels(labels), grid)

    # -- after fitting -----------------------------------------------------------------------
    def stability(self, X, seeds: Sequence[int] | None = None) -> dict:
        """ARI between the chosen clustering and refits at the chosen (N, K) with other seeds.

        Each refit redoes the Baum–Welch restarts and K-means with a new seed; ``seeds`` default
        to :func:`stability_seeds` (10 seeds).
        """
        self._check_fitted()
        seeds = list(seeds) if seeds is not None else stability_seeds(self.random_state)
        aris = []
        for seed in seeds:
            other = StrategyRecogniser(
                n_hidden_grid=(self.n_hidden_,), k_grid=(self.k_,), representation=self.representation,
                compare=(), n_restarts=self.n_restarts, max_iter=self.max_iter,
                tol_per_symbol=self.tol_per_symbol, screen_iter=self.screen_iter, random_state=seed, n_features=self.n_features,
            ).fit(X)
            aris.append(float(adjusted_rand_score(self.labels_, other.labels_)))
        return {"seeds": seeds, "ari": [round(a, 6) for a in aris],
                "mean": round(float(np.mean(aris)), 6), "min": round(float(np.min(aris)), 6)}

    def predict(self, X) -> np.ndarray:
        """Strategy of new teams: Viterbi under the chosen HMM, then the nearest strategy centroid.

        With a trimmed representation every new sequence must be at least ``trim_length_`` long.
        """
        self._check_fitted()
        data = X if isinstance(X, TeamSequences) else TeamSequences.from_mapping(
            dict(X) if isinstance(X, Mapping) else {str(i): s for i, s in enumerate(X)}, self.alphabet_, min_length=1
        )
        if data.alphabet.size != self.alphabet_.size:
            raise StrategyError(
                f"The new teams use {data.alphabet.size} symbols but the recogniser was fitted on {self.alphabet_.size}."
            )
        paths = viterbi_paths(self.fits_[self.n_hidden_].model, data.symbols)
        if self.representation != "occupancy":
            short = [t for t, p in zip(data.teams, paths, strict=True) if len(p) < self.trim_length_]
            if short:
                raise StrategyError(
                    f"Team {short[0]!r} is shorter than the {self.trim_length_} events the fitted teams were trimmed to."
                )
            paths = [p[: self.trim_length_] for p in paths]
        feats = represent(self.representation, paths, self.n_hidden_)
        centroids = np.stack([self.features_[self.labels_ == k].mean(axis=0) for k in range(self.k_)])
        dist = ((feats[:, None, :] - centroids[None, :, :]) ** 2).sum(axis=2)
        return dist.argmin(axis=1).astype(np.int64)

    def _check_fitted(self) -> None:
        if not hasattr(self, "labels_"):
            raise StrategyError("The recogniser has not been fitted yet; call fit() first.")

    @property
    def assignments_(self) -> dict[str, int]:
        """Team → strategy index."""
        self._check_fitted()
        return {t: int(s) for t, s in zip(self.teams_, self.labels_, strict=True)}
