"""MaxEnt IRL: recovery of a known θ, the gradient, event features from the human trials."""

from __future__ import annotations

import numpy as np
import pytest

from mesh.data import load_trials
from mesh.learn.irl import maxent_irl, maxent_objective, source_log_weights
from mesh.learn.irl_features import FEATURE_NAMES, segment_features, trial_team_features


def _synthetic(seed: int, n_samples: int = 3000, n_demo: int = 400):
    rng = np.random.default_rng(seed)
    samples = rng.poisson([3, 6, 4, 2, 1, 2], size=(n_samples, 6)).astype(float)
    theta = rng.normal(size=6)
    logits = samples @ theta
    p = np.exp(logits - logits.max())
    demo = samples[rng.choice(n_samples, n_demo, p=p / p.sum())]
    return theta, demo, samples


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_known_theta(seed):
    true, demo, samples = _synthetic(seed)
    theta, info = maxent_irl(demo, samples, l2=0.01)
    cos = theta @ true / np.linalg.norm(theta) / np.linalg.norm(true)
    assert info["converged"] and cos >= 0.95


def test_importance_weights_recover_theta_from_a_biased_sample_set():
    rng = np.random.default_rng(3)
    pool = rng.poisson([3, 6, 4, 2, 1, 2], size=(6000, 6)).astype(float)
    true = np.array([0.6, -0.4, 0.3, 0.8, -0.2, 0.5])
    p = np.exp(pool @ true - (pool @ true).max())
    demo = pool[rng.choice(len(pool), 400, p=p / p.sum())]
    q = np.where(pool[:, 3] > 2, 0.8, 0.2)  # a proposal that over-samples soup pickups
    idx = rng.random(len(pool)) < q
    theta, _ = maxent_irl(demo, pool[idx], -np.log(q[idx]), l2=0.01)
    assert theta @ true / np.linalg.norm(theta) / np.linalg.norm(true) >= 0.95


def test_gradient_matches_finite_differences():
    _, demo, samples = _synthetic(4, 300, 50)
    th = np.random.default_rng(0).normal(size=6) * 0.1
    lw = np.full(len(samples), -np.log(len(samples)))
    _, g = maxent_objective(th, demo, samples, lw, 0.1)
    eps = 1e-6
    num = [(maxent_objective(th + eps * e, demo, samples, lw, 0.1)[0]
            - maxent_objective(th - eps * e, demo, samples, lw, 0.1)[0]) / (2 * eps) for e in np.eye(6)]
    np.testing.assert_allclose(g, num, rtol=1e-4, atol=1e-6)


def test_source_weights_are_equal_per_source():
    lw = source_log_weights([np.zeros((3, 6)), np.zeros((7, 6))])
    w = np.exp(lw)
    assert w[:3].sum() == pytest.approx(1.0) and w[3:].sum() == pytest.approx(1.0)


def test_trial_features_count_served_soups_and_onions():
    tr = load_trials(split="train", layouts=["cramped_room"])[0]
    f = trial_team_features(tr)
    assert f.shape == (tr.n_steps, len(FEATURE_NAMES))
    assert f[:, FEATURE_NAMES.index("soup_served")].sum() == tr.soups
    onions = f[:, 0].sum() + f[:, 1].sum()
    assert onions >= 3 * tr.soups and f[:, 0].sum() <= onions / 2 + 1
    segs = segment_features(f, 100)
    assert segs.shape == (tr.n_steps // 100, 6)
    np.testing.assert_allclose(segs.sum(0), f[: 100 * len(segs)].sum(0))
