"""Team subtask sequences: from an event table to one symbol array per team.

An event table has one row per subtask a player completed, with columns ``team``, a time column
(``t`` for the 2019 trials, ``time`` for your own data), ``player`` and ``subtask``. Rows are ordered
by (team, time, player) where the player order is the alphabet's: within one step player 0's subtask
comes before player 1's, which is the paper's ξ = (g¹₁, g²₁, ..., g¹_T, g²_T).

Documented skips: a row with an empty ``subtask`` marks a team that exists but did nothing at that
time; it carries no symbol. A team whose rows are all empty has no events. Teams with no events or
fewer than ``min_length`` symbols raise :class:`StrategyError`, unless ``on_bad_team="skip"``, in
which case they are left out and listed, with the reason, in :attr:`TeamSequences.skipped`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd

from mesh.strategy.alphabet import Alphabet
from mesh.strategy.errors import StrategyError

DEFAULT_MIN_LENGTH = 10
OnBadTeam = Literal["raise", "skip"]


@dataclass
class TeamSequences:
    """One integer symbol array per team, the alphabet, and what each team achieved."""

    teams: list[str]
    symbols: list[np.ndarray]
    alphabet: Alphabet
    soups: dict[str, float] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.teams)

    @property
    def lengths(self) -> list[int]:
        """Number of symbols of each team."""
        return [len(s) for s in self.symbols]

    @classmethod
    def from_mapping(
        cls,
        sequences: Mapping[str, Sequence[int]],
        alphabet: Alphabet,
        min_length: int = DEFAULT_MIN_LENGTH,
        on_bad_team: OnBadTeam = "raise",
    ) -> TeamSequences:
        """Build from ``{team: [symbol, ...]}`` (symbols already encoded)."""
        teams, arrays, skipped = [], [], {}
        for team, seq in sequences.items():
            arr = np.asarray(seq, dtype=np.int64).ravel()
            if arr.size and (arr.min() < 0 or arr.max() >= alphabet.size):
                raise StrategyError(
                    f"Team {team!r} has a symbol outside 0..{alphabet.size - 1} (the alphabet has {alphabet.size})."
                )
            reason = _length_problem(str(team), arr.size, min_length)
            if reason:
                if on_bad_team == "raise":
                    raise StrategyError(f"{reason[:-1]}; leave such teams out (they are listed) with "
                                        "`mesh strategies fit --skip-bad-teams` (Settings(on_bad_team='skip')).")
                skipped[str(team)] = reason
                continue
            teams.append(str(team))
            arrays.append(arr)
        return cls(teams, arrays, alphabet, skipped=skipped)


def _length_problem(team: str, n: int, min_length: int) -> str | None:
    if n == 0:
        return f"Team {team!r} has no subtask events, so it has no strategy to recognise."
    if n < min_length:
        return (
            f"Team {team!r} has only {n} subtask events, fewer than the minimum of {min_length} "
            "needed to recognise a strategy."
        )
    return None


def sequences_from_table(
    table: pd.DataFrame,
    alphabet: Alphabet | None = None,
    time_column: str | None = None,
    min_length: int = DEFAULT_MIN_LENGTH,
    on_bad_team: OnBadTeam = "raise",
) -> TeamSequences:
    """Encode an event table (see the module docstring) into per-team symbol arrays.

    ``alphabet`` defaults to the players and subtask names seen in the table. A subtask or player
    the alphabet does not know raises :class:`StrategyError`. A ``score`` column (5 points per soup)
    gives each team's soups; without it, soups are the count of ``serve_soup`` events when the
    alphabet has that subtask.
    """
    time_column = time_column or ("t" if "t" in table.columns else "time")
    missing = [c for c in ("team", time_column, "player", "subtask") if c not in table.columns]
    if missing:
        raise StrategyError(
            f"The event table lacks the column(s) {', '.join(missing)}; it needs team, {time_column}, player and subtask."
        )
    if table.empty:
        raise StrategyError("The event table has no rows, so there are no teams to recognise strategies of.")
    df = table.copy()
    df["team"] = df["team"].astype(str)
    has_event = df["subtask"].notna() & (df["subtask"].astype(str).str.strip() != "")
    events = df[has_event]
    if alphabet is None:
        if events.empty:
            raise StrategyError("The event table has no subtask events in any team.")
        alphabet = Alphabet.from_values(events["player"].tolist(), events["subtask"].astype(str).tolist())
    sub_pos = events["subtask"].astype(str).map(alphabet.subtask_positions)
    if sub_pos.isna().any():
        bad = events.loc[sub_pos.isna()].iloc[0]
        raise StrategyError(
            f"Unknown subtask name {bad['subtask']!r} in team {bad['team']!r}: "
            f"expected one of {', '.join(alphabet.subtasks)}."
        )
    ply_pos = events["player"].map(alphabet.player_positions)
    if ply_pos.isna().any():
        bad = events.loc[ply_pos.isna()].iloc[0]
        raise StrategyError(
            f"Unknown player {bad['player']!r} in team {bad['team']!r}: the players are {list(alphabet.players)}."
        )
    events = events.assign(_p=ply_pos.astype(int), _sym=ply_pos.astype(int) * len(alphabet.subtasks) + sub_pos.astype(int))
    events = events.sort_values(["team", time_column, "_p"], kind="stable")
    grouped = {team: g["_sym"].to_numpy(np.int64) for team, g in events.groupby("team", sort=False)}
    ordered = {team: grouped.get(team, np.zeros(0, np.int64)) for team in pd.unique(df["team"])}
    seqs = TeamSequences.from_mapping(ordered, alphabet, min_length=min_length, on_bad_team=on_bad_team)
    seqs.soups = _soups(df, seqs.teams, alphabet, grouped)
    return seqs


def _soups(df: pd.DataFrame, teams: list[str], alphabet: Alphabet, grouped: dict[str, np.ndarray]) -> dict[str, float]:
    if "score" in df.columns:
        score = df.groupby("team")["score"].max()
        return {t: float(score[t]) / 5.0 for t in teams if pd.notna(score.get(t))}
    if "serve_soup" in alphabet.subtasks:
        serve = alphabet.subtask_index("serve_soup")
        return {t: float(np.sum(grouped[t] % len(alphabet.subtasks) == serve)) for t in teams}
    return {}
