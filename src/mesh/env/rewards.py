"""Shaping rewards read from the engine's events (Carroll et al., 2019), batched over N games.

The sparse reward is the soup value the engine returns on delivery (shared by both chefs). The
dense shaping of "On the Utility of Learning about Humans for Human-AI Coordination" adds, per chef:

* ``ingredient_in_pot`` (+3): the chef put an ingredient into a pot (``EV_POT_ONION``; tomatoes,
  absent from the 2019 layouts, count too: ``EV_POT_TOMATO``);
* ``useful_dish_pickup`` (+3): the chef took a dish from a dispenser while fewer dishes were in play
  than pots cooking or ready (``EV_PICKUP_DISH_DISPENSER`` with flag ``F_USEFUL_DISH``);
* ``soup_pickup`` (+5): the chef scooped a ready soup out of a pot with a dish (``EV_PICKUP_SOUP_POT``).

``mode="own"`` gives each chef its own shaping (as Carroll et al.'s PPO code does);
``mode="shared"`` gives both chefs the sum of the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesh.env.events import (
    EV_PICKUP_DISH_DISPENSER,
    EV_PICKUP_SOUP_POT,
    EV_POT_ONION,
    EV_POT_TOMATO,
    F_USEFUL_DISH,
    Events,
)

SHAPING_MODES = ("own", "shared")


@dataclass(frozen=True)
class Shaping:
    """Shaping reward per event kind (defaults: Carroll et al.'s values)."""

    ingredient_in_pot: float = 3.0
    useful_dish_pickup: float = 3.0
    soup_pickup: float = 5.0


CARROLL_SHAPING = Shaping()


def shaping_rewards(events: Events, shaping: Shaping = CARROLL_SHAPING) -> np.ndarray:
    """Each chef's shaping reward for one step of N games: float32 array (N, 2)."""
    code = events.code
    out = np.zeros(code.shape, np.float32)
    out[(code == EV_POT_ONION) | (code == EV_POT_TOMATO)] = shaping.ingredient_in_pot
    out[(code == EV_PICKUP_DISH_DISPENSER) & ((events.flags & F_USEFUL_DISH) != 0)] = shaping.useful_dish_pickup
    out[code == EV_PICKUP_SOUP_POT] = shaping.soup_pickup
    return out


def player_rewards(sparse: np.ndarray, events: Events, factor: float = 0.0,
                   shaping: Shaping = CARROLL_SHAPING, mode: str = "own") -> np.ndarray:
    """Training reward per chef, (N, 2) float32: the shared sparse reward plus ``factor`` x shaping."""
    if mode not in SHAPING_MODES:
        raise ValueError(f"unknown shaping mode {mode!r}; choose 'own' or 'shared'")
    out = np.repeat(np.asarray(sparse, np.float32)[:, None], 2, axis=1)
    if factor:
        dense = shaping_rewards(events, shaping)
        if mode == "shared":
            dense = np.repeat(dense.sum(axis=1, keepdims=True), 2, axis=1)
        out += np.float32(factor) * dense
    return out


__all__ = ["Shaping", "CARROLL_SHAPING", "SHAPING_MODES", "shaping_rewards", "player_rewards"]
