"""The batched game state: fixed-shape NumPy arrays for N games at once.

A single game is a batch of one. Object codes: 0 nothing, 1 onion, 2 tomato, 3 dish, 4 soup.
A soup (in a pot, on a counter or held) has three numbers: onions, tomatoes and cooking tick;
the tick is -1 while the soup is idle (not cooking) and counts up once per step while it cooks,
up to the recipe's cook time, when the soup is ready (overcooked-ai's ``cooking_tick``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

NOTHING, ONION, TOMATO, DISH, SOUP = range(5)
OBJECT_NAMES = ("nothing", "onion", "tomato", "dish", "soup")
OBJECT_CODES = {name: i for i, name in enumerate(OBJECT_NAMES)}

# Actions, in overcooked-ai's index order.
NORTH, SOUTH, EAST, WEST, STAY, INTERACT = range(6)
N_ACTIONS = 6
ACTION_NAMES = ("up", "down", "right", "left", "stay", "interact")


@dataclass
class GameState:
    """N games. Shapes: pos, ori, held (N, 2); held_soup (N, 2, 3); obj (N, C); soup (N, C, 3); t (N,)."""

    pos: np.ndarray  # int32 cell index per player
    ori: np.ndarray  # int8 direction 0..3 per player
    held: np.ndarray  # int8 object code per player
    held_soup: np.ndarray  # int16 (onions, tomatoes, tick) of a held soup
    obj: np.ndarray  # int8 object code per cell (counters and pots)
    soup: np.ndarray  # int16 (onions, tomatoes, tick) per cell
    t: np.ndarray  # int32 timestep per game

    @property
    def n(self) -> int:
        return int(self.pos.shape[0])

    @classmethod
    def empty(cls, n: int, n_cells: int) -> GameState:
        return cls(
            pos=np.zeros((n, 2), np.int32),
            ori=np.zeros((n, 2), np.int8),
            held=np.zeros((n, 2), np.int8),
            held_soup=np.zeros((n, 2, 3), np.int16),
            obj=np.zeros((n, n_cells), np.int8),
            soup=np.zeros((n, n_cells, 3), np.int16),
            t=np.zeros(n, np.int32),
        )

    def copy(self) -> GameState:
        return GameState(**{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def select(self, idx) -> GameState:
        """The games at ``idx`` (an index array or slice) as a new batch (a copy)."""
        if isinstance(idx, int | np.integer):
            idx = [int(idx)]
        return GameState(**{f.name: getattr(self, f.name)[idx].copy() for f in fields(self)})

    def assign(self, idx, other: GameState) -> None:
        """Write the games of ``other`` into positions ``idx`` of this batch."""
        for f in fields(self):
            getattr(self, f.name)[idx] = getattr(other, f.name)

    @classmethod
    def concat(cls, states: list[GameState]) -> GameState:
        return cls(**{f.name: np.concatenate([getattr(s, f.name) for s in states]) for f in fields(cls)})

    def equals(self, other: GameState) -> bool:
        """Bit-for-bit equality of every array."""
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    def diff(self, other: GameState) -> list[str]:
        """Names of the arrays that differ (for error messages)."""
        return [f.name for f in fields(self) if not np.array_equal(getattr(self, f.name), getattr(other, f.name))]
