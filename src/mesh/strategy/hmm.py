"""Baum–Welch fits of one categorical HMM per layout (with random restarts) and Viterbi paths."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from hmmlearn.base import BaseHMM
from hmmlearn.hmm import CategoricalHMM

DEFAULT_RESTARTS = 5
DEFAULT_MAX_ITER = 200
DEFAULT_TOL_PER_SYMBOL = 1e-4
DEFAULT_SCREEN_ITER: int | None = None


class CountingCategoricalHMM(CategoricalHMM):
    """hmmlearn's ``CategoricalHMM`` with two E-step hot spots vectorised; same numbers.

    Emission counts use one ``np.bincount`` instead of ``np.add.at`` and posteriors are normalised
    in place without hmmlearn's general ``normalize``; together ~25% less time per EM iteration on
    these short sequences. ``tests/strategy/test_hmm.py`` checks it matches ``CategoricalHMM``.
    """

    def _compute_posteriors_scaling(self, fwdlattice, bwdlattice):
        posteriors = fwdlattice * bwdlattice
        total = posteriors.sum(axis=1, keepdims=True)
        total[total == 0] = 1.0
        posteriors /= total
        return posteriors

    def _accumulate_sufficient_statistics(self, stats, X, lattice, posteriors, fwdlattice, bwdlattice):
        BaseHMM._accumulate_sufficient_statistics(
            self, stats=stats, X=X, lattice=lattice, posteriors=posteriors,
            fwdlattice=fwdlattice, bwdlattice=bwdlattice,
        )
        if "e" in self.params:
            n = self.n_components
            idx = (X[:, 0].astype(np.int64)[:, None] * n + np.arange(n)).ravel()
            counts = np.bincount(idx, weights=posteriors.ravel(), minlength=self.n_features * n)
            stats["obs"] += counts.reshape(self.n_features, n).T


@dataclass
class HMMFit:
    """The best of several Baum–Welch restarts for one number of hidden states."""

    model: CategoricalHMM
    n_hidden: int
    log_likelihood: float
    seed: int
    restart_seeds: list[int]
    restart_log_likelihoods: list[float]
    n_iter: int
    converged: bool

    def to_json(self) -> dict:
        """JSON-ready summary (no parameters)."""
        return {
            "n_hidden": self.n_hidden,
            "log_likelihood": round(self.log_likelihood, 4),
            "seed": self.seed,
            "restart_seeds": self.restart_seeds,
            "restart_log_likelihoods": [round(v, 4) for v in self.restart_log_likelihoods],
            "n_iter": self.n_iter,
            "converged": self.converged,
        }


def restart_seeds(random_state: int, n_hidden: int, n_restarts: int) -> list[int]:
    """The fixed seeds of the restarts for ``n_hidden`` states, derived from ``random_state``."""
    ss = np.random.SeedSequence([int(random_state), int(n_hidden)])
    return [int(s) for s in ss.generate_state(n_restarts, dtype=np.uint32)]


@contextmanager
def _quiet_hmmlearn():
    """hmmlearn logs convergence chatter as warnings; the fit records convergence itself."""
    log = logging.getLogger("hmmlearn")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)


def fit_hmm(
    sequences: Sequence[np.ndarray],
    n_hidden: int,
    n_features: int,
    random_state: int = 0,
    n_restarts: int = DEFAULT_RESTARTS,
    max_iter: int = DEFAULT_MAX_ITER,
    tol_per_symbol: float = DEFAULT_TOL_PER_SYMBOL,
    screen_iter: int | None = DEFAULT_SCREEN_ITER,
) -> HMMFit:
    """Fit ``CategoricalHMM(n_hidden)`` to all ``sequences`` by Baum–Welch; keep the best restart.

    EM stops when the total log-likelihood gains less than ``tol_per_symbol`` × (number of symbols).
    With ``screen_iter`` set, every restart first runs that many EM iterations and only the best one
    is carried on to convergence (``restart_log_likelihoods`` are then the screening values); with
    ``None`` (the default) every restart runs to convergence. Screening after 10 iterations is ~2×
    faster but on the 2019 trials ends at clearly worse log-likelihoods, so it is off by default.
    """
    X = np.concatenate(sequences).reshape(-1, 1)
    lengths = [len(s) for s in sequences]
    seeds = restart_seeds(random_state, n_hidden, n_restarts)
    best: CategoricalHMM | None = None
    best_ll, best_seed, lls = -np.inf, seeds[0], []
    with _quiet_hmmlearn():
        for seed in seeds:
            model = CountingCategoricalHMM(
                n_components=n_hidden,
                n_features=n_features,
                n_iter=min(screen_iter, max_iter) if screen_iter else max_iter,
                tol=tol_per_symbol * len(X),
                random_state=seed,
                implementation="scaling",
            )
            model.fit(X, lengths)
            ll = float(model.score(X, lengths))
            lls.append(ll)
            if ll > best_ll:
                best, best_ll, best_seed = model, ll, seed
    assert best is not None
    iters = int(best.monitor_.iter)
    if screen_iter and not best.monitor_.converged and max_iter > screen_iter:
        best.init_params = ""  # carry on from the screened parameters
        best.n_iter = max_iter - screen_iter
        with _quiet_hmmlearn():
            best.fit(X, lengths)
        best_ll = float(best.score(X, lengths))
        iters += int(best.monitor_.iter)
    return HMMFit(
        model=best,
        n_hidden=n_hidden,
        log_likelihood=best_ll,
        seed=best_seed,
        restart_seeds=seeds,
        restart_log_likelihoods=lls,
        n_iter=iters,
        converged=bool(best.monitor_.converged),
    )


def viterbi_paths(model: CategoricalHMM, sequences: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The most likely hidden-state sequence of each team under ``model``."""
    X = np.concatenate(sequences).reshape(-1, 1)
    lengths = [len(s) for s in sequences]
    _, states = model.decode(X, lengths, algorithm="viterbi")
    return np.split(states.astype(np.int64), np.cumsum(lengths)[:-1])


def top_emissions(model: CategoricalHMM, names: Sequence[str], n: int = 3) -> list[list[tuple[str, float]]]:
    """For each hidden state, its ``n`` most likely symbols with their probabilities."""
    out = []
    for row in model.emissionprob_:
        idx = np.argsort(row)[::-1][:n]
        out.append([(names[i], round(float(row[i]), 3)) for i in idx])
    return out
