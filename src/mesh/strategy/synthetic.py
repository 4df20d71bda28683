"""Synthetic team sequences from known HMMs, for testing that the recogniser recovers groups.

Six "phase" states emit over the paper's 14-symbol alphabet (player × subtask):

0. player 0 fetches and places onions      3. player 0 takes dishes, soups, serves
1. player 1 takes dishes, soups, serves     4. both players fetch onions
2. player 1 fetches and places onions       5. both players take dishes, soups, serve

Two ready-made families of generating HMMs share these emissions and differ only in transitions:

* ``"roles"``: role specialisation both ways — player 0 cooks and player 1 serves (0↔1), the
  reverse (2↔3) — and taking turns at everything (0→3→2→1→0, complete-as-needed). Each stays in a
  state with probability 0.7. ``"roles2"`` is its first two models.
* ``"tempo"``: three strategies over the same states 0→1→2→3 — slow cycle (sticky), fast cycle,
  and the cycle run backwards — so they differ only in dwell times and order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

_N_SUB = 7
_ONION = (0, 1)  # pickup_onion, place_onion
_SERVE = (2, 4, 6)  # pickup_dish, pickup_soup, serve_soup


def _phase_emissions(noise: float = 0.05) -> np.ndarray:
    """The 6 phase states' emission table over the 14 symbols."""
    def symbols(player: int, subtasks: Sequence[int]) -> list[int]:
        return [player * _N_SUB + s for s in subtasks]

    phases = [
        symbols(0, _ONION), symbols(1, _SERVE), symbols(1, _ONION), symbols(0, _SERVE),
        symbols(0, _ONION) + symbols(1, _ONION), symbols(0, _SERVE) + symbols(1, _SERVE),
    ]
    table = np.full((len(phases), 2 * _N_SUB), noise / (2 * _N_SUB))
    for i, syms in enumerate(phases):
        table[i, syms] += (1 - noise) / len(syms)
    return table


@dataclass(frozen=True)
class GeneratingHMM:
    """A known categorical HMM to sample team sequences from."""

    startprob: np.ndarray
    transmat: np.ndarray
    emissionprob: np.ndarray

    def sample(self, length: int, rng: np.random.Generator) -> np.ndarray:
        """One symbol sequence of ``length``."""
        n_states, n_symbols = self.emissionprob.shape
        out = np.empty(length, dtype=np.int64)
        state = rng.choice(n_states, p=self.startprob)
        for i in range(length):
            out[i] = rng.choice(n_symbols, p=self.emissionprob[state])
            state = rng.choice(n_states, p=self.transmat[state])
        return out


def _cycle(states: Sequence[int], dwell: float, n: int = 6) -> np.ndarray:
    """Transitions that stay with prob ``dwell`` and otherwise move to the next state of the cycle."""
    trans = np.eye(n)
    for i, s in enumerate(states):
        nxt = states[(i + 1) % len(states)]
        trans[s] = 0.0
        trans[s, s] = dwell
        trans[s, nxt] += 1 - dwell
    return trans


def _model(states: Sequence[int], dwell: float) -> GeneratingHMM:
    start = np.zeros(6)
    start[states[0]] = 1.0
    return GeneratingHMM(start, _cycle(states, dwell), _phase_emissions())


def generating_family(name: str) -> list[GeneratingHMM]:
    """The generating HMMs of family ``"roles"``, ``"roles2"`` or ``"tempo"`` (see the module docstring)."""
    if name == "roles":
        return [_model([0, 1], 0.7), _model([2, 3], 0.7), _model([0, 3, 2, 1], 0.7)]
    if name == "roles2":
        return [_model([0, 1], 0.7), _model([2, 3], 0.7)]
    if name == "tempo":
        return [_model([0, 1, 2, 3], 0.9), _model([0, 1, 2, 3], 0.2), _model([3, 2, 1, 0], 0.6)]
    raise ValueError(f"unknown synthetic family {name!r}")


def sample_teams(
    models: Sequence[GeneratingHMM],
    teams_per_group: int = 6,
    length_range: tuple[int, int] = (150, 300),
    seed: int = 0,
) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """Sample ``teams_per_group`` teams from each model; returns (team → symbols, team → group)."""
    rng = np.random.default_rng(seed)
    seqs, truth = {}, {}
    for g, model in enumerate(models):
        for j in range(teams_per_group):
            team = f"g{g}_team{j:02d}"
            seqs[team] = model.sample(int(rng.integers(*length_range, endpoint=True)), rng)
            truth[team] = g
    return seqs, truth

