"""The observation alphabet: one symbol per (player, subtask) pair, so roles survive encoding.

Symbol ``i`` stands for ``players[i // len(subtasks)]`` doing ``subtasks[i % len(subtasks)]``; its
name is ``"<player>:<subtask>"``. With the paper's 7 subtasks and 2 players there are 14 symbols:
``0:pickup_onion`` (0) ... ``0:serve_soup`` (6), ``1:pickup_onion`` (7) ... ``1:serve_soup`` (13).
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable
from dataclasses import dataclass
from functools import cached_property

from mesh.strategy.errors import StrategyError

PAPER_SUBTASKS: tuple[str, ...] = (
    "pickup_onion",
    "place_onion",
    "pickup_dish",
    "place_dish",
    "pickup_soup",
    "place_soup",
    "serve_soup",
)
PAPER_PLAYERS: tuple[int, ...] = (0, 1)


@dataclass(frozen=True)
class Alphabet:
    """Players and subtasks, in order; the product is the HMM's symbol set."""

    players: tuple[Hashable, ...] = PAPER_PLAYERS
    subtasks: tuple[str, ...] = PAPER_SUBTASKS

    def __post_init__(self) -> None:
        if not self.players:
            raise StrategyError("The alphabet needs at least one player.")
        if not self.subtasks:
            raise StrategyError("The alphabet needs at least one subtask name.")
        if len(set(self.players)) != len(self.players):
            raise StrategyError(f"The alphabet's players repeat: {list(self.players)}.")
        if len(set(self.subtasks)) != len(self.subtasks):
            raise StrategyError(f"The alphabet's subtask names repeat: {list(self.subtasks)}.")

    @classmethod
    def from_values(cls, players: Iterable[Hashable], subtasks: Iterable[str]) -> Alphabet:
        """An alphabet of the distinct ``players`` and ``subtasks`` seen, each sorted."""
        return cls(tuple(sorted(set(players), key=_sort_key)), tuple(sorted({str(s) for s in subtasks})))

    @property
    def size(self) -> int:
        """Number of symbols (players × subtasks)."""
        return len(self.players) * len(self.subtasks)

    @property
    def symbols(self) -> list[str]:
        """Symbol names, indexed by symbol."""
        return [f"{p}:{s}" for p in self.players for s in self.subtasks]

    def player_index(self, player: Hashable) -> int:
        """Position of ``player``; raises :class:`StrategyError` for an unknown player."""
        try:
            return self.player_positions[player]
        except KeyError:
            raise StrategyError(
                f"Unknown player {player!r}: the alphabet's players are {list(self.players)}."
            ) from None

    def subtask_index(self, subtask: str) -> int:
        """Position of ``subtask``; raises :class:`StrategyError` for an unknown name."""
        try:
            return self.subtask_positions[subtask]
        except KeyError:
            raise StrategyError(
                f"Unknown subtask name {subtask!r}: expected one of {', '.join(self.subtasks)}."
            ) from None

    def encode(self, player: Hashable, subtask: str) -> int:
        """The symbol of ``player`` doing ``subtask``."""
        return self.player_index(player) * len(self.subtasks) + self.subtask_index(subtask)

    def decode(self, symbol: int) -> tuple[Hashable, str]:
        """The (player, subtask) pair of ``symbol``."""
        p, s = divmod(int(symbol), len(self.subtasks))
        return self.players[p], self.subtasks[s]

    def to_json(self) -> dict[str, list]:
        """JSON-ready description (players, subtasks, symbol names)."""
        return {"players": [_jsonable(p) for p in self.players], "subtasks": list(self.subtasks),
                "symbols": self.symbols}

    @cached_property
    def player_positions(self) -> dict[Hashable, int]:
        """Player → position."""
        return {p: i for i, p in enumerate(self.players)}

    @cached_property
    def subtask_positions(self) -> dict[str, int]:
        """Subtask name → position."""
        return {s: i for i, s in enumerate(self.subtasks)}


def _sort_key(value: Hashable) -> tuple[int, float, str]:
    """Numbers first in numeric order, then everything else by its text."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        return (0, float(value), "")
    return (1, 0.0, str(value))


def _jsonable(value: Hashable) -> int | float | str:
    """A player label as JSON: numbers stay numbers (numpy scalars unwrapped), the rest as text."""
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, int | float | str) and not isinstance(value, bool):
        return value
    return str(value)

