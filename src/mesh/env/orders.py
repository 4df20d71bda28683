"""Orders one chef sees: a batched order layer over the unchanged :class:`mesh.env.Engine`.

Each game has a current *order*, one of ``kinds`` (``"onion"``: a soup of 3 onions, ``"tomato"``:
3 tomatoes), drawn per soup from the game's own seeded NumPy Generator. A delivered soup pays
``value`` only if it is the ordered soup; a wrong or mixed soup pays 0. After every delivery,
right or wrong, that game's order is redrawn. Only the *seer* chef is shown the order
(:func:`order_features`); the other has to read it from the seer's play.

The engine and its kernels are untouched: :meth:`OrderedEngine.step` calls the engine's step and
recomputes the reward from the soups held before the step and the step's serve events (a chef who
serves delivers the soup it held when the step began: each chef makes one interaction per step).
Games without orders never go through this layer.

Tomato soups under the 2019 rules (``mesh.env.kernels``): a pot takes an ingredient only while it
holds fewer than 3 items *of the same kind*, so pots never mix onions and tomatoes; the third
tomato starts cooking by itself, the soup is ready after the layout's cook time for (0, 3)
(``Layout.cook_time``, 20 ticks unless the layout says otherwise) and, as for onions, the tick
keeps counting afterwards. The engine's own reward for a tomato soup is its layout's value
(0 unless the layout's orders list it); this layer ignores the engine's reward. Mixed soups only
arise under ``rules="new"``.

Quick start::

    from mesh.env.orders import OrderedEngine
    eng = OrderedEngine("orders_room", seer=0)
    state = eng.reset(64, seed=1)          # eng.orders: (64,) index into eng.kinds
    res = eng.step(state, actions)         # res.reward by order; res.right, res.wrong: soups per game
    obs = eng.featurize(state)             # (64, 2, 96 + 2): the order shown to the seer only
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesh.env.engine import Engine, StepResult
from mesh.env.events import EV_SERVE_SOUP
from mesh.env.features import featurize
from mesh.env.layout import Layout
from mesh.env.state import GameState

# The soup each order kind asks for: (onions, tomatoes).
ORDER_SOUPS: dict[str, tuple[int, int]] = {"onion": (3, 0), "tomato": (0, 3)}
DEFAULT_KINDS = ("onion", "tomato")
OBSERVER = "observer"  # a viewer who plays no chef (a figure, a replay, a researcher)


@dataclass
class OrderStepResult(StepResult):
    """A step's result with the reward by order and, per game, how many soups were right or wrong."""

    right: np.ndarray  # (N,) int8: soups delivered this step that were the ordered soup
    wrong: np.ndarray  # (N,) int8: soups delivered this step that were not (wrong kind or mixed)


def check_kinds(kinds) -> tuple[str, ...]:
    """``kinds`` as a tuple, or ValueError naming what is wrong (unknown or repeated kinds, none)."""
    out = tuple(str(k) for k in kinds)
    unknown = [k for k in out if k not in ORDER_SOUPS]
    if not out or unknown or len(set(out)) != len(out):
        raise ValueError(f"order kinds must be distinct names among {', '.join(ORDER_SOUPS)}, got {list(out)}.")
    return out


def _seer_array(seer, n: int) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(seer, dtype=np.int64), (n,)).copy()
    if arr.size and (arr.min() < 0 or arr.max() > 1):
        raise ValueError(f"the seer must be chef 0 or chef 1, got {sorted(set(arr.tolist()))}.")
    return arr


def order_features(orders, seer, n_players: int = 2, n_kinds: int = len(DEFAULT_KINDS)) -> np.ndarray:
    """The order as each chef sees it: (N, n_players, n_kinds) float32, the one-hot of game g's
    order in the seer's row (``seer``: one chef for all games or an (N,) array) and zeros elsewhere."""
    o = np.asarray(orders, dtype=np.int64).reshape(-1)
    n = o.shape[0]
    s = _seer_array(seer, n)
    if o.size and (o.min() < 0 or o.max() >= n_kinds):
        raise ValueError(f"orders must be indices 0..{n_kinds - 1}.")
    out = np.zeros((n, n_players, n_kinds), np.float32)
    out[np.arange(n), s, o] = 1.0
    return out


def with_order_features(obs: np.ndarray, orders, seer, n_kinds: int = len(DEFAULT_KINDS)) -> np.ndarray:
    """``obs`` (N, 2, D), e.g. :func:`mesh.env.features.featurize`'s 96 features, with
    :func:`order_features` appended: (N, 2, D + n_kinds) float32 (a new array; ``obs`` is unchanged)."""
    return np.concatenate([obs, order_features(orders, seer, obs.shape[1], n_kinds)], axis=2)


class OrderedEngine:
    """N games of one layout with an order per game that only the seer chef sees.

    ``layout``: a layout (or its name) or an :class:`Engine` to wrap; ``seer``: the chef (0 or 1)
    shown the order, for all games, or an (N,) array given to :meth:`reset`; ``kinds``: the order
    kinds (:data:`ORDER_SOUPS`); ``value``: what the ordered soup pays. ``orders`` (N,) holds each
    game's current order as an index into ``kinds`` (it may be assigned, e.g. in tests).
    """

    def __init__(self, layout: Layout | str | Engine, seer=0, kinds=DEFAULT_KINDS, value: float = 20.0,
                 rules: str = "2019"):
        self.engine = layout if isinstance(layout, Engine) else Engine(layout, rules=rules)
        self.layout = self.engine.layout
        self.rules = self.engine.rules
        self.kinds = check_kinds(kinds)
        self.soups = np.array([ORDER_SOUPS[k] for k in self.kinds], np.int64)  # (k, 2) onions, tomatoes
        self.value = float(value)
        self._seer_default = seer
        self.seer = _seer_array(seer, 1)
        self.orders = np.zeros(0, np.int8)
        self.served = np.zeros(0, np.int64)  # soups delivered per game since reset (orders drawn - 1)
        self._rngs: list[np.random.Generator] = []

    @property
    def n_kinds(self) -> int:
        return len(self.kinds)

    def reset(self, n: int = 1, seed: int = 0, seer=None) -> GameState:
        """N games at the layout's start, each with its first order drawn. Game g's orders come from
        its own Generator (``SeedSequence(seed).spawn(n)[g]``): the same seed gives the same orders
        for the same play, whatever the other games do."""
        state = self.engine.reset(n)
        self.seer = _seer_array(self._seer_default if seer is None else seer, n)
        self._rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]
        self.orders = np.array([self._draw(g) for g in range(n)], np.int8)
        self.served = np.zeros(n, np.int64)
        return state

    def _draw(self, g: int) -> int:
        return int(self._rngs[g].integers(self.n_kinds))

    def step(self, state: GameState, actions, check: bool = True) -> OrderStepResult:
        """The engine's step (in place) with the reward by order: a delivered soup pays ``value`` if it
        is game g's ordered soup, else 0; each delivery, in player order, redraws that game's order.
        ``events`` are the engine's (reused by its next step of the same batch size)."""
        if state.n != self.orders.shape[0]:
            raise ValueError(f"the state has {state.n} games but the orders were reset for {self.orders.shape[0]}.")
        held = state.held_soup[:, :, :2].copy()  # what each chef holds before the step
        res = self.engine.step(state, actions, check=check)
        n = state.n
        reward = np.zeros(n, np.float32)
        right = np.zeros(n, np.int8)
        wrong = np.zeros(n, np.int8)
        for g, p in np.argwhere(res.events.code == EV_SERVE_SOUP):
            want = self.soups[self.orders[g]]
            if held[g, p, 0] == want[0] and held[g, p, 1] == want[1]:
                reward[g] += self.value
                right[g] += 1
            else:
                wrong[g] += 1
            self.orders[g] = self._draw(g)
            self.served[g] += 1
        return OrderStepResult(reward, res.events, right, wrong)

    def order_kind(self, game: int = 0) -> str:
        """The current order of game ``game`` by name (``'onion'``, ``'tomato'``)."""
        return self.kinds[int(self.orders[game])]

    def seen_order(self, game: int = 0, viewer: int | str = OBSERVER, observer: bool = False) -> str | None:
        """The order game ``game``'s ``viewer`` may see: chef ``viewer`` (0 or 1) sees it if it is the
        seer, else None; :data:`OBSERVER` sees it only with ``observer=True``."""
        if viewer == OBSERVER:
            return self.order_kind(game) if observer else None
        if viewer not in (0, 1):
            raise ValueError(f"a viewer is chef 0, chef 1 or {OBSERVER!r}, got {viewer!r}.")
        return self.order_kind(game) if int(self.seer[game]) == viewer else None

    def order_features(self) -> np.ndarray:
        """:func:`order_features` of the current orders: (N, 2, n_kinds)."""
        return order_features(self.orders, self.seer, 2, self.n_kinds)

    def featurize(self, state: GameState) -> np.ndarray:
        """:func:`mesh.env.features.featurize`'s 96 features with the order appended: (N, 2, 96 + n_kinds)."""
        return with_order_features(featurize(self.layout, state, rules=self.rules), self.orders, self.seer,
                                   self.n_kinds)
