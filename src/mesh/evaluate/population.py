"""Scores against the held-out population, split by member (``per_partner`` of ``mesh evaluate``).

:func:`per_partner` takes the soups of every game and the member each game was played with (the
:class:`mesh.agents.members.PopulationAgent`'s ``game_members``) and gives one row per
member: its games, its mean soups and the held-out strategy label of its team (the train-protocol
strategy result's ``holdout_assignments``; None where the team was not placed).
:func:`games_for` says how many games a batch needs so that every member plays the same number.
"""

from __future__ import annotations

import numpy as np

from mesh.errors import MeshError
from mesh.strategy.artefacts import load_result


def holdout_strategies(layout: str) -> dict[str, int]:
    """Test-split team -> strategy of ``layout`` from the train-protocol strategy result ({} if none)."""
    try:
        result = load_result(layout, "train")
    except (MeshError, OSError, ValueError):
        return {}
    return {str(t): int(s) for t, s in (result.get("holdout_assignments") or {}).items()}


def games_for(partner, games: int) -> int:
    """How many games to play with ``partner`` for ``games`` per partner: with the population partner
    (it has ``games_per_member``) ``games`` with every member, set on the agent; else ``games``."""
    if not hasattr(partner, "games_per_member"):
        return games
    partner.games_per_member = games
    return games * len(partner.population)


def per_partner(soups: np.ndarray, game_members: np.ndarray, members: list[tuple[str, int]],
                strategies: dict[str, int] | None = None) -> list[dict]:
    """One row per member, in member order: ``{member, trial_id, player, games, soups_mean, strategy}``.

    ``soups`` (G,) and ``game_members`` (G,) (member index per game) are of the same games;
    ``members`` is the population's (trial_id, player) list. A member without games has
    ``games`` 0 and ``soups_mean`` None.
    """
    soups = np.asarray(soups, np.float64)
    game_members = np.asarray(game_members, np.int64)
    if soups.shape != game_members.shape:
        raise ValueError(f"{soups.shape[0]} games of soups but {game_members.shape[0]} member assignments.")
    counts = np.bincount(game_members, minlength=len(members))
    sums = np.bincount(game_members, weights=soups, minlength=len(members))
    strat = strategies or {}
    rows = []
    for i, (trial_id, player) in enumerate(members):
        n = int(counts[i])
        rows.append({"member": f"{trial_id}:{player}", "trial_id": trial_id, "player": int(player), "games": n,
                     "soups_mean": float(sums[i] / n) if n else None, "strategy": strat.get(trial_id)})
    return rows
