"""Exact reproducibility of the committed strategy fits, the K-means tie rule, and held-out labels."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from sklearn.cluster import KMeans
from typer.testing import CliRunner

from mesh.cli import app
from mesh.strategy.artefacts import load_result
from mesh.strategy.clustering import canonical_labels, kmeans_labels, pick_restart
from mesh.strategy.exact_kmeans import partition_inertia


def test_tie_rule_prefers_lower_inertia_then_smallest_canonical_labels():
    x = np.array([[0.0], [1.0], [10.0], [11.0]])
    good, bad = np.array([1, 1, 0, 0]), np.array([0, 1, 1, 1])
    assert pick_restart(x, [bad, good]).tolist() == [0, 0, 1, 1]
    # two partitions of equal inertia (a symmetric square): the lexicographically smaller canonical one
    sq = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0]])
    a, b = np.array([0, 0, 1, 1]), np.array([0, 1, 0, 1])
    assert partition_inertia(sq.astype(int), a) == partition_inertia(sq.astype(int), b) == 1
    assert pick_restart(sq, [b, a]).tolist() == pick_restart(sq, [a, b]).tolist() == [0, 0, 1, 1]


def test_restarts_are_scikit_learns_own_stream():
    """The exact restarts draw the same starts as KMeans(n_init=10, random_state=seed) and, where no
    team is tied between centres, end where scikit-learn's floating-point Lloyd does."""
    rng = np.random.default_rng(3)
    x = rng.integers(0, 4, size=(15, 30)).astype(float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for k in (2, 3, 5):
            ref = KMeans(n_clusters=k, n_init=10, random_state=7).fit_predict(x)
            assert kmeans_labels(x, k, 7).tolist() == canonical_labels(ref).tolist()


def test_assign_labels_every_held_out_team():
    result = CliRunner().invoke(app, ["strategies", "assign", "--layout", "cramped_room", "--protocol", "train",
                                      "--split", "test", "--json"])
    assert result.exit_code == 0, result.output
    res = json.loads(result.stdout)
    committed = load_result("cramped_room", "train")
    test_teams = {t for t in committed["holdout_assignments"]} | set(committed["holdout_skipped"] or {})
    assert set(res["teams"]) | set(res["skipped"]) == test_teams and not res["skipped"]
    assert res["in_sample"] == []  # none of them was fitted on
    assert res["teams"] == committed["holdout_assignments"]
    assert set(res["teams"].values()) <= set(range(committed["k"]))


def test_assign_rejects_unknown_split():
    result = CliRunner().invoke(app, ["strategies", "assign", "--layout", "cramped_room", "--split", "dev"])
    assert result.exit_code == 2 and "'dev' is not one of test, train, all" in result.output  # a usage error


@pytest.mark.reproduce
def test_verify_refits_every_committed_pair_identically():
    result = CliRunner().invoke(app, ["strategies", "verify", "--json"])
    res = json.loads(result.stdout.strip().splitlines()[-1])
    assert res["differences"] == [] and (res["pairs"], res["identical"]) == (10, 10), res["differences"][:3]
    assert result.exit_code == 0
