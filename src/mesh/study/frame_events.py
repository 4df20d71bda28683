"""The step between two frames a simulated participant received, for its agent's ``observe``.

A frame carries the state only; an agent that learns from the game's events (a signalling partner
that starts a new signal once a soup is served, a cook whose belief reads which soups paid) needs the
step's events too. :class:`FrameStepper` finds them by stepping the engine from the earlier frame's
state on all 36 joint actions at once and keeping the first whose state is the later frame's (the
bot's own action first). The seer knows the order the soup was judged by (the earlier frame's), so
its result says which served soups were right, as :class:`mesh.env.orders.OrderStepResult` does.
"""

from __future__ import annotations

import numpy as np

from mesh.env.engine import Engine, StepResult
from mesh.env.events import EV_SERVE_SOUP, Events
from mesh.env.features import featurize
from mesh.env.layout import Layout
from mesh.env.orders import ORDER_SOUPS, OrderStepResult
from mesh.env.state import N_ACTIONS, GameState

_COMPARED = ("pos", "ori", "held", "held_soup", "obj", "soup")


class FrameStepper:
    """Events of the step between consecutive frames of one game on ``layout``."""

    def __init__(self, layout: Layout, rules: str = "2019"):
        self.layout = layout
        self.engine = Engine(layout, rules=rules)
        self.joint = np.array([[a, b] for a in range(N_ACTIONS) for b in range(N_ACTIONS)], np.int64)

    def between(self, before: GameState, after: GameState, own: int = 0, own_action: int | None = None,
                order: str | None = None) -> StepResult | None:
        """The step from ``before`` to ``after`` (one game each): the engine's reward and events, with
        ``right``/``wrong`` by ``order`` when it is known; None if no joint action leads there."""
        batch = before.select(np.zeros(len(self.joint), np.int64))
        held = batch.held_soup[:1, :, :2].copy()
        res = self.engine.step(batch, self.joint, check=False)
        ok = np.ones(len(self.joint), bool)
        for name in _COMPARED:
            ok &= (getattr(batch, name).reshape(len(self.joint), -1)
                   == getattr(after, name).reshape(1, -1)).all(axis=1)
        if own_action is not None:
            ok_own = ok & (self.joint[:, own] == own_action)
            ok = ok_own if ok_own.any() else ok
        if not ok.any():
            return None
        k = int(np.flatnonzero(ok)[0])
        ev = Events(res.events.code[k:k + 1].copy(), res.events.cell[k:k + 1].copy(),
                    res.events.flags[k:k + 1].copy())
        if order is None:
            return StepResult(res.reward[k:k + 1].copy(), ev)
        want = ORDER_SOUPS[order]
        served = np.flatnonzero(ev.code[0] == EV_SERVE_SOUP)
        right = sum(int(held[0, p, 0] == want[0] and held[0, p, 1] == want[1]) for p in served)
        return OrderStepResult(np.array([20.0 * right], np.float32), ev, np.array([right], np.int8),
                               np.array([len(served) - right], np.int8))


def order_obs(layout: Layout, state: GameState, chef: int, order: str | None, kinds: tuple[str, ...]) -> np.ndarray:
    """What an agent in chef ``chef``'s seat is given on a hidden-order kitchen: the 96 features and
    the order one-hot in its own row when it sees the order (zeros otherwise): (1, 2, 96 + kinds)."""
    obs = featurize(layout, state)
    extra = np.zeros((1, 2, len(kinds)), np.float32)
    if order is not None and order in kinds:
        extra[0, chef, kinds.index(order)] = 1.0
    return np.concatenate([obs, extra], axis=2)
