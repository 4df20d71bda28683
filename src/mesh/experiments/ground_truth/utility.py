"""Hidden utilities: linear rewards over a chef's own event features, for partners of known style.

After Hidden-Utility Self-Play (Yu et al., ICLR 2023): a biased partner maximises w · φ(own events)
(plus, here, the team's task reward, so that it still cooks). φ holds the paper's 6 IRL features
(:mod:`mesh.learn.irl_features`, of the chef's own events) and what else separates play:

* ``onion_pickup`` / ``dish_dispenser``: which ingredient or dish the chef fetches;
* ``place_counter`` / ``pickup_counter``: whether it drops items on counters (passing) or
  carries them to their goal;
* ``pot_first`` / ``pot_second``: which pot it uses (pots in cell order; a one-pot layout never
  fires the second).

A *style class* is a sign pattern over these features (:data:`CLASSES`: ``cook`` fills pots and
never plates, scoops or serves; ``server`` scoops and serves and never touches onions); a *style* is
one weight vector drawn from its class (:func:`draw_styles`: magnitudes and the extra features
vary), so held-out styles differ from the training styles in their weights while keeping their
label. Weights are in soups' currency: the task reward gives 20 per soup.

No style can farm its utility. A class likes only *goal* events, which the kitchen bounds (onions
into a pot until it is full, soups out of a pot and served), never a pickup: a liked pickup made
a loop of picking an item up and putting it down again worth more than cooking (measured with the
first classes, docs/ground-truth.md). For the same reason a style's two counter weights add up
to at most −:data:`COUNTER_MARGIN`, so dropping an item and taking it back always costs.

The partners train on the reward kind ``hidden_utility`` (:func:`make_reward`), registered with
the trainer's public hook :func:`mesh.learn.shaping.register_reward_kind` when this module is
imported, and declared as a ``mesh.rewards`` entry point so that a worker process finds it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesh.env import events as ev
from mesh.env.events import Events
from mesh.env.layout import Layout
from mesh.errors import MeshError
from mesh.learn.irl_features import FEATURE_NAMES as IRL_FEATURES
from mesh.learn.irl_features import event_features
from mesh.learn.shaping import Reward, RewardConfig, register_reward_kind

EXTRA_FEATURES = ("onion_pickup", "dish_dispenser", "place_counter", "pickup_counter", "pot_first", "pot_second")
FEATURE_NAMES = (*IRL_FEATURES, *EXTRA_FEATURES)
N_FEATURES = len(FEATURE_NAMES)
_F = {name: i for i, name in enumerate(FEATURE_NAMES)}

_PLACE_COUNTER = (ev.EV_PLACE_ONION_COUNTER, ev.EV_PLACE_TOMATO_COUNTER, ev.EV_PLACE_DISH_COUNTER,
                  ev.EV_PLACE_SOUP_COUNTER)
_PICKUP_COUNTER = (ev.EV_PICKUP_ONION_COUNTER, ev.EV_PICKUP_TOMATO_COUNTER, ev.EV_PICKUP_DISH_COUNTER,
                   ev.EV_PICKUP_SOUP_COUNTER)


def pot_cells(layout: Layout) -> np.ndarray:
    """Cell indices (row-major) of the layout's pots, in order."""
    return np.flatnonzero(np.asarray([ch == "P" for row in layout.grid for ch in row]))


def chef_features(code: np.ndarray, flags: np.ndarray, cell: np.ndarray, pots: np.ndarray) -> np.ndarray:
    """(..., N_FEATURES) float32 features of each chef's own events (arrays of any shape (...))."""
    code = np.asarray(code)
    cell = np.asarray(cell)
    into_pot = code == ev.EV_POT_ONION
    extra = np.stack([
        (code == ev.EV_PICKUP_ONION_DISPENSER) | (code == ev.EV_PICKUP_ONION_COUNTER),
        code == ev.EV_PICKUP_DISH_DISPENSER,
        np.isin(code, _PLACE_COUNTER),
        np.isin(code, _PICKUP_COUNTER),
        into_pot & (cell == (pots[0] if len(pots) else -2)),
        into_pot & (cell == (pots[1] if len(pots) > 1 else -2)),
    ], axis=-1).astype(np.float32)
    return np.concatenate([event_features(code, flags), extra], axis=-1)


# Sign patterns of the style classes: +1 the chef likes the event, -1 it avoids it (0: free).
# Likes are goal events only (see the module docstring); pickups are only ever avoided.
CLASSES: dict[str, dict[str, int]] = {
    "cook": {"onion_in_empty_pot": 1, "onion_in_partial_pot": 1, "dish_pickup": -1, "soup_pickup_pot": -1,
             "soup_served": -1},
    "server": {"soup_pickup_pot": 1, "soup_served": 1, "onion_pickup": -1, "onion_in_empty_pot": -1,
               "onion_in_partial_pot": -1},
}
FREE = ("place_counter", "pot_first", "pot_second")  # drawn per style, either sign
COUNTER_MARGIN = 0.5  # place_counter + pickup_counter <= -COUNTER_MARGIN: no drop-and-take-back loop pays
# Magnitudes of the avoided events in a pool (:func:`avoid_range`): strong enough that a class
# refuses the other's work although every soup pays 20 — except where the layout forces the
# roles (forced coordination: the pot side must cook *and* serve, the other side fetch onions
# *and* dishes), where a refusal would stop every soup, so the aversions stay preferences.
AVOID = (10.0, 16.0)
AVOID_BY_LAYOUT = {"forced_coordination": (3.0, 8.0)}


def avoid_range(layout: str) -> tuple[float, float]:
    """The avoided events' magnitudes of ``layout``'s pool (:data:`AVOID`, :data:`AVOID_BY_LAYOUT`)."""
    return AVOID_BY_LAYOUT.get(layout, AVOID)


@dataclass(frozen=True)
class Style:
    """One partner's hidden utility: its class label, name and weights over :data:`FEATURE_NAMES`."""

    name: str
    label: int
    klass: str
    weights: tuple[float, ...]

    def as_dict(self) -> dict:
        return {"name": self.name, "label": self.label, "class": self.klass,
                "weights": dict(zip(FEATURE_NAMES, self.weights, strict=True))}


def draw_styles(per_class: int, seed: int = 0, classes: tuple[str, ...] = tuple(CLASSES),
                low: float = 3.0, high: float = 8.0, free: float = 3.0,
                avoid: tuple[float, float] | None = None) -> list[Style]:
    """``per_class`` styles of every class: the class's signs times magnitudes uniform in
    [``low``, ``high``], the :data:`FREE` features uniform in [−``free``, ``free``], ``pickup_counter``
    uniform in the same range but at most −``place_counter`` − :data:`COUNTER_MARGIN`; reproducible
    by ``seed``.

    ``avoid`` = (lo, hi): the magnitudes of the avoided events (sign −1) are mapped linearly from
    [``low``, ``high``] onto [lo, hi] instead — the same random draws, so the same styles with
    stronger aversions (purer classes)."""
    rng = np.random.default_rng(seed)
    out = []
    for label, klass in enumerate(classes):
        for i in range(per_class):
            w = np.zeros(N_FEATURES)
            for feat, sign in CLASSES[klass].items():
                size = rng.uniform(low, high)
                if sign < 0 and avoid is not None:
                    size = avoid[0] + (size - low) / (high - low) * (avoid[1] - avoid[0])
                w[_F[feat]] = sign * size
            for feat in FREE:
                w[_F[feat]] = rng.uniform(-free, free)
            pickup = rng.uniform(-free, free)
            w[_F["pickup_counter"]] = min(pickup, -w[_F["place_counter"]] - COUNTER_MARGIN)
            out.append(Style(f"{klass}{i}", label, klass, tuple(float(round(x, 3)) for x in w)))
    return out


def utility(features: np.ndarray, weights) -> np.ndarray:
    """w · φ over the last axis."""
    return np.asarray(features, np.float32) @ np.asarray(weights, np.float32)


def make_reward(config: RewardConfig) -> Reward:
    """The ``hidden_utility`` reward of ``config``: ``utility . phi`` over the learner's *own* event
    features (:func:`chef_features`, ``config.pots`` the layout's pot cells) plus the shared soup
    value; a one-sentence :class:`MeshError` unless ``config.utility`` holds :data:`N_FEATURES` finite weights."""
    if len(config.utility) != N_FEATURES or not np.all(np.isfinite(config.utility)):
        raise MeshError(f"a hidden utility needs {N_FEATURES} finite weights, got {config.utility!r}.")
    weights = list(config.utility)
    pots = np.asarray(config.pots, np.int64)

    def reward(sparse: np.ndarray, events: Events, learner: np.ndarray, env_steps: float) -> np.ndarray:
        rows = np.arange(sparse.shape[0])
        own = chef_features(events.code[rows, learner], events.flags[rows, learner], events.cell[rows, learner], pots)
        return utility(own, weights) + np.asarray(sparse, np.float32)

    return reward


register_reward_kind("hidden_utility", make_reward)

__all__ = ["make_reward", "FEATURE_NAMES", "N_FEATURES", "CLASSES", "AVOID", "AVOID_BY_LAYOUT", "COUNTER_MARGIN", "avoid_range", "Style", "draw_styles", "chef_features", "pot_cells", "utility"]
