"""Representations: trimming, and which ones survive renumbering the hidden states."""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import pdist

from mesh.strategy.representations import common_length, occupancy, onehot, state_index

PATHS = [np.array([0, 0, 1, 2, 2, 1]), np.array([2, 2, 2, 0, 1]), np.array([1, 0, 1, 0, 1, 0, 2])]
PERM = np.array([2, 0, 1])  # state s is renamed PERM[s]


def test_trimmed_to_the_shortest_path():
    assert common_length(PATHS) == 5
    assert state_index(PATHS, 3).shape == (3, 5)
    assert onehot(PATHS, 3).shape == (3, 15)
    assert occupancy(PATHS, 3).shape == (3, 3 + 9)


def test_onehot_and_occupancy_do_not_depend_on_state_numbering():
    renamed = [PERM[p] for p in PATHS]
    for rep in (onehot, occupancy):
        assert np.allclose(pdist(rep(PATHS, 3)), pdist(rep(renamed, 3)))


def test_state_index_depends_on_state_numbering():
    renamed = [PERM[p] for p in PATHS]
    assert not np.allclose(pdist(state_index(PATHS, 3)), pdist(state_index(renamed, 3)))


def test_occupancy_rows_are_frequencies():
    feats = occupancy(PATHS, 3)
    assert np.allclose(feats[:, :3].sum(axis=1), 1.0)
    assert np.allclose(feats[:, 3:].sum(axis=1), 1.0)
