"""Feature vectors of a team's Viterbi path, one row per team, for K-means.

* ``state_index`` (the paper's, default): the path trimmed to the common length, as the raw state
  numbers. Depends on the arbitrary numbering of hidden states: K-means treats state 4 as "closer" to
  state 3 than to state 0.
* ``onehot``: the trimmed path, one-hot per position (N columns per step). Renumbering the states
  only permutes columns, so distances (a scaled Hamming distance) do not change.
* ``occupancy``: the share of time in each state and the frequency of each state→state transition
  (N + N² columns), over the whole untrimmed path. Invariant to renumbering and to length.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from mesh.strategy.errors import StrategyError

DEFAULT_REPRESENTATION = "state_index"


def common_length(paths: Sequence[np.ndarray]) -> int:
    """Length every path is trimmed to: the shortest path's."""
    return min(len(p) for p in paths)


def state_index(paths: Sequence[np.ndarray], n_hidden: int) -> np.ndarray:
    """The paper's representation: trimmed state-index vectors."""
    length = common_length(paths)
    return np.stack([p[:length] for p in paths]).astype(np.float64)


def onehot(paths: Sequence[np.ndarray], n_hidden: int) -> np.ndarray:
    """Trimmed paths, one-hot encoded per position."""
    idx = state_index(paths, n_hidden).astype(np.int64)
    return np.eye(n_hidden)[idx].reshape(len(paths), -1)


def occupancy(paths: Sequence[np.ndarray], n_hidden: int) -> np.ndarray:
    """State-occupancy shares and transition frequencies of each full path."""
    rows = []
    for p in paths:
        occ = np.bincount(p, minlength=n_hidden) / len(p)
        trans = np.zeros((n_hidden, n_hidden))
        if len(p) > 1:
            np.add.at(trans, (p[:-1], p[1:]), 1.0)
            trans /= len(p) - 1
        rows.append(np.concatenate([occ, trans.ravel()]))
    return np.stack(rows)


REPRESENTATIONS: dict[str, Callable[[Sequence[np.ndarray], int], np.ndarray]] = {
    "state_index": state_index,
    "onehot": onehot,
    "occupancy": occupancy,
}


def represent(name: str, paths: Sequence[np.ndarray], n_hidden: int) -> np.ndarray:
    """Features of ``paths`` under the representation ``name``."""
    try:
        fn = REPRESENTATIONS[name]
    except KeyError:
        raise StrategyError(
            f"Unknown representation {name!r}: choose one of {', '.join(REPRESENTATIONS)}."
        ) from None
    return fn(paths, n_hidden)
