"""The HMM fit: the vectorised CategoricalHMM matches hmmlearn's, restarts keep the best."""

from __future__ import annotations

import numpy as np
from hmmlearn.hmm import CategoricalHMM

from mesh.strategy.hmm import CountingCategoricalHMM, fit_hmm, viterbi_paths


def _data():
    rng = np.random.default_rng(0)
    seqs = [rng.integers(0, 14, size=int(rng.integers(40, 80))) for _ in range(6)]
    return seqs, np.concatenate(seqs).reshape(-1, 1), [len(s) for s in seqs]


def test_counting_hmm_matches_hmmlearn():
    _, X, lengths = _data()
    kw = dict(n_components=3, n_features=14, n_iter=15, tol=0.0, random_state=4, implementation="scaling")
    ours, ref = CountingCategoricalHMM(**kw).fit(X, lengths), CategoricalHMM(**kw).fit(X, lengths)
    assert np.allclose(ours.emissionprob_, ref.emissionprob_, atol=1e-9)
    assert np.allclose(ours.transmat_, ref.transmat_, atol=1e-9)
    assert np.isclose(ours.score(X, lengths), ref.score(X, lengths))


def test_best_restart_is_kept_and_paths_cover_every_team():
    seqs, _, lengths = _data()
    fit = fit_hmm(seqs, 3, 14, random_state=1, n_restarts=3)
    assert fit.log_likelihood == max(fit.restart_log_likelihoods)
    assert fit.model.n_features == 14 and len(fit.restart_seeds) == 3
    paths = viterbi_paths(fit.model, seqs)
    assert [len(p) for p in paths] == lengths and all(p.max() < 3 for p in paths)
