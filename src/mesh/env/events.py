"""Per-step, per-player events emitted by the engine.

Each step gives every player at most one interaction event (``code``), the cell it happened on
(``cell``, -1 when none) and flags about its consequences. Subtasks, IRL features, shaping rewards
and fluency activity are all read from these arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Event codes (one per player per step).
EV_NONE = 0  # no interact pressed
EV_NOOP = 1  # interact pressed, nothing happened
EV_PICKUP_ONION_DISPENSER = 2
EV_PICKUP_TOMATO_DISPENSER = 3
EV_PICKUP_DISH_DISPENSER = 4
EV_PICKUP_ONION_COUNTER = 5
EV_PICKUP_TOMATO_COUNTER = 6
EV_PICKUP_DISH_COUNTER = 7
EV_PICKUP_SOUP_COUNTER = 8
EV_PICKUP_SOUP_POT = 9  # a dish scooped a ready soup out of a pot
EV_PLACE_ONION_COUNTER = 10
EV_PLACE_TOMATO_COUNTER = 11
EV_PLACE_DISH_COUNTER = 12
EV_PLACE_SOUP_COUNTER = 13
EV_POT_ONION = 14  # an onion went into a pot
EV_POT_TOMATO = 15
EV_SERVE_SOUP = 16  # a soup was delivered at a serving window
EV_COOK_START = 17  # an empty-handed interact started cooking (newer rules only)

EVENT_NAMES = (
    "none", "noop", "pickup_onion_dispenser", "pickup_tomato_dispenser", "pickup_dish_dispenser",
    "pickup_onion_counter", "pickup_tomato_counter", "pickup_dish_counter", "pickup_soup_counter",
    "pickup_soup_pot", "place_onion_counter", "place_tomato_counter", "place_dish_counter",
    "place_soup_counter", "pot_onion", "pot_tomato", "serve_soup", "cook_start",
)

# Flags (bits), per player per step.
F_POT_WAS_EMPTY = 1  # the ingredient went into an empty pot
F_POT_FILLED = 2  # the ingredient made the pot full (3 items)
F_COOK_STARTED = 4  # cooking started because of this action
F_USEFUL_DISH = 8  # a dish taken from a dispenser while fewer dishes were in play than cooking/ready pots
F_SERVE_REWARDED = 16  # the served soup matched an order and earned its value
F_ALL_POTS_FULL = 32  # after this action every pot of the layout held 3 items (set on the filling player)

FLAG_NAMES = {F_POT_WAS_EMPTY: "pot_was_empty", F_POT_FILLED: "pot_filled", F_COOK_STARTED: "cook_started",
              F_USEFUL_DISH: "useful_dish", F_SERVE_REWARDED: "serve_rewarded",
              F_ALL_POTS_FULL: "all_pots_full"}


@dataclass
class Events:
    """Events of one step for N games: arrays of shape (N, 2)."""

    code: np.ndarray  # int8
    cell: np.ndarray  # int16, -1 where no interaction
    flags: np.ndarray  # uint8 bit set

    @classmethod
    def empty(cls, n: int) -> Events:
        return cls(np.zeros((n, 2), np.int8), np.full((n, 2), -1, np.int16), np.zeros((n, 2), np.uint8))

    def has(self, flag: int) -> np.ndarray:
        return (self.flags & flag) != 0

    def copy(self) -> Events:
        return Events(self.code.copy(), self.cell.copy(), self.flags.copy())
