"""Shared helpers for the strategy tests: synthetic event tables."""

from __future__ import annotations

import pandas as pd
import pytest

from mesh.strategy.alphabet import Alphabet
from mesh.strategy.synthetic import generating_family, sample_teams


def to_table(seqs: dict, alphabet: Alphabet | None = None, score: float | None = None) -> pd.DataFrame:
    """Event rows (team, t, player, subtask) of symbol sequences, one symbol per step."""
    alphabet = alphabet or Alphabet()
    rows = []
    for team, seq in seqs.items():
        for t, sym in enumerate(seq):
            player, subtask = alphabet.decode(int(sym))
            rows.append({"team": team, "t": t, "player": player, "subtask": subtask, "score": score})
    return pd.DataFrame(rows)


@pytest.fixture(scope="session")
def roles_teams():
    """Three known generating HMMs (two role splits and taking turns), 5 teams each."""
    return sample_teams(generating_family("roles"), teams_per_group=5, length_range=(150, 300), seed=3)


@pytest.fixture(scope="session")
def roles2_teams():
    """Two known generating HMMs (role specialisation one way and the other), 6 teams each."""
    return sample_teams(generating_family("roles2"), teams_per_group=6, length_range=(100, 200), seed=4)
