"""Signalling partners: the seer shows each order by where it stands, in its class's own convention.

A partner (chef 1 on a hidden-order kitchen, :mod:`mesh.experiments.hidden.kitchens`) sees each
order (its features' last two entries) and, before anything else, walks to a *signal cell* and
stands there for ``dwell`` steps. Class ``left-onion`` stands on the left cell for an onion soup and
on the right one for a tomato soup; class ``left-tomato`` the other way round. The two classes are
mirror images: pooled over classes, where a partner stands says nothing about the order, and once
a soup is served nothing on the board says which convention was kept. Then it plates and serves
whatever the pot holds (a wrong soup pays nothing: the order layer, :mod:`mesh.env.orders`).

A *style* varies everything but the convention (:func:`draw_styles`): how long it signals, whether
it waits for the soup on its signal cell or at home, when it fetches a dish, how often it idles
and how often it acts at random. Styles are split train / validation / test by style
(:data:`SPLIT_SIZES`), the same number of each class in every split.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mesh.agents.members import assign_games
from mesh.env.agent import Agent
from mesh.env.events import EV_SERVE_SOUP
from mesh.env.layout import Layout
from mesh.env.state import DISH, N_ACTIONS, NOTHING, SOUP, STAY, GameState
from mesh.experiments.hidden.kitchens import Kitchen, kitchen, pot_contents, pot_ready, step_towards

CLASSES = ("left-onion", "left-tomato")  # class c shows order o on signal cell CONVENTION[c][o]
CONVENTION = ((0, 1), (1, 0))
PER_CLASS = 30
SPLIT_SIZES = {"train": 20, "validation": 5, "test": 5}  # styles per class
STYLE_SEED = 31


@dataclass(frozen=True)
class Style:
    """One partner: its class (the convention) and how it plays otherwise."""

    name: str
    label: int  # index into CLASSES
    split: str
    dwell: int  # steps it stands on its signal cell before working
    wait_on_signal: bool  # waits for the soup on its signal cell (else at home)
    dish_at: int  # fetches a dish once the pot holds this many items (3: once it cooks)
    idle: float  # probability of standing still in a step
    epsilon: float  # probability of a random action in a step

    def to_dict(self) -> dict:
        return asdict(self)


def draw_styles(per_class: int = PER_CLASS, seed: int = STYLE_SEED) -> list[Style]:
    """``per_class`` styles of each class. The i-th style of every class plays alike in everything
    but the convention (one draw, given to each class), so no style feature goes with a class."""
    rng = np.random.default_rng(seed)
    splits = [s for s, n in SPLIT_SIZES.items() for _ in range(n)]
    if len(splits) != per_class:
        raise ValueError(f"split sizes {SPLIT_SIZES} do not add up to {per_class} styles per class")
    draws = [dict(dwell=int(rng.integers(3, 13)), wait_on_signal=bool(rng.random() < 0.5),
                  dish_at=int(rng.integers(1, 4)), idle=round(float(rng.uniform(0.0, 0.15)), 3),
                  epsilon=round(float(rng.uniform(0.0, 0.06)), 3)) for _ in range(per_class)]
    seen: dict[str, int] = {}
    names = []
    for split in splits:  # left-onion-train0, ..., left-onion-test4: the split is in the name
        names.append(f"{split}{seen.get(split, 0)}")
        seen[split] = seen.get(split, 0) + 1
    return [Style(name=f"{cls}-{names[i]}", label=label, split=splits[i], **draws[i])
            for label, cls in enumerate(CLASSES) for i in range(per_class)]


def styles_of(split: str | None = None) -> list[Style]:
    """The pool's styles, or those of one split (``train``, ``validation``, ``test``)."""
    styles = draw_styles()
    return styles if split is None else [s for s in styles if s.split == split]


class StylePool:
    """Names and labels of a partner pool, in the shape :class:`mesh.agents.members.PolicyPool` has
    (``members`` as ``(name, 0)`` pairs), so that ``mesh evaluate`` reports per partner."""

    def __init__(self, styles: list[Style]):
        self.styles = list(styles)
        self.members = [(s.name, 0) for s in styles]
        self.labels = [s.label for s in styles]

    def __len__(self) -> int:
        return len(self.styles)

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.styles]


class StylePartner(Agent):
    """A scripted partner pool of either family: game g is played by style ``pool.styles[game_members[g]]``
    (blocks of ``games_per_member`` games, as :class:`mesh.agents.members.PopulationAgent` shares them
    out); ``switch_at``: the step at which every partner swaps its convention (the class-switching
    partner). Subclasses read their styles' own fields in :meth:`reset` after :meth:`_deal`."""

    def __init__(self, styles: list, seed: int | None = None, games_per_member: int | None = None,
                 switch_at: int | None = None, name: str | None = None):
        super().__init__(seed)
        self.population = StylePool(styles)
        self.games_per_member = games_per_member
        self.switch_at = switch_at
        self.game_members = np.zeros(0, np.int64)
        self._switched = False
        if name:
            self.name = name

    # -- the population interface the evaluation reads ------------------------------------------
    @property
    def members(self) -> list[str]:
        return self.population.names

    @property
    def game_member_names(self) -> list[str]:
        return [self.population.names[j] for j in self.game_members]

    @property
    def game_labels(self) -> np.ndarray:
        """Every game's class label now (after a switch, the new one)."""
        labels = np.asarray(self.population.labels, np.int64)[self.game_members]
        return 1 - labels if self._switched else labels

    def _deal(self) -> list:
        """Share the styles out over this reset's games; each game's style, with its class, idle share
        and random share set per game and the step count and switch cleared."""
        self.game_members = assign_games(self.n, len(self.population), self.games_per_member)
        st = [self.population.styles[j] for j in self.game_members]
        self._label = np.array([s.label for s in st], np.int64)
        self._idle = np.array([s.idle for s in st])
        self._eps = np.array([s.epsilon for s in st])
        self._t = 0
        self._switched = False
        return st


class SignalPartner(StylePartner):
    """The signalling seer (a :class:`StylePartner`)."""

    name = "signal"

    # -- playing --------------------------------------------------------------------------------
    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self.k: Kitchen = kitchen(layout.name)
        st = self._deal()
        self._dwell = np.array([s.dwell for s in st], np.int64)
        self._wait_signal = np.array([s.wait_on_signal for s in st], bool)
        self._dish_at = np.array([s.dish_at for s in st], np.int64)
        self._signalled = np.zeros(self.n, bool)
        self._stood = np.zeros(self.n, np.int64)

    def _signal_cell(self, g: int, order: int) -> int:
        label = int(self._label[g]) ^ int(self._switched)
        return self.k.signal_cells[CONVENTION[label][order]]

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        """The distribution :meth:`act` draws from: ``epsilon`` spread over the 6 actions, then
        ``idle`` on STAY, the rest on the scripted choice (computed without advancing the script)."""
        if self.layout is None or self.n != state.n:
            raise RuntimeError("call reset(layout, index) for the right number of games before action_probs().")
        orders = np.argmax(obs[np.arange(state.n), self.index, -2:], axis=1)
        signalled, stood = self._signalled.copy(), self._stood.copy()
        try:
            picks = [self._act_one(state, g, int(orders[g])) for g in range(state.n)]
        finally:
            self._signalled, self._stood = signalled, stood
        eps, idle = self._eps, self._idle
        out = np.repeat((eps / N_ACTIONS)[:, None], N_ACTIONS, axis=1)
        out[:, STAY] += (1 - eps) * idle
        out[np.arange(state.n), picks] += (1 - eps) * (1 - idle)
        return out

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        if self.layout is None or self.n != state.n:
            raise RuntimeError("call reset(layout, index) for the right number of games before act().")
        if self.switch_at is not None and self._t >= self.switch_at:
            self._switched = True
        orders = np.argmax(obs[np.arange(state.n), self.index, -2:], axis=1)
        u = self.rng.random((state.n, 2))
        out = np.empty(state.n, np.int64)
        for g in range(state.n):
            if u[g, 0] < self._eps[g]:
                out[g] = int(self.rng.integers(0, N_ACTIONS))
            elif u[g, 1] < self._idle[g]:
                out[g] = STAY
            else:
                out[g] = self._act_one(state, g, int(orders[g]))
        self._t += 1
        return out

    def _act_one(self, state: GameState, g: int, order: int) -> int:
        k, i = self.k, int(self.index[g])
        pos, ori, other = int(state.pos[g, i]), int(state.ori[g, i]), int(state.pos[g, 1 - i])
        held = int(state.held[g, i])
        if not self._signalled[g] and held == NOTHING:
            cell = self._signal_cell(g, order)
            if pos != cell:
                return step_towards(k, pos, ori, other, cell, interact=False)
            self._stood[g] += 1
            if self._stood[g] >= self._dwell[g]:
                self._signalled[g] = True
            return STAY
        wait = self._signal_cell(g, order) if self._wait_signal[g] else k.partner_home
        if held == SOUP:
            return step_towards(k, pos, ori, other, k.serve, interact=True)
        a, b, tick = pot_contents(k, state, g)
        if held == DISH:
            if pot_ready(k, state, g):
                return step_towards(k, pos, ori, other, k.pot, interact=True)
            return step_towards(k, pos, ori, other, wait, interact=False)
        if held == NOTHING and (a + b >= self._dish_at[g] or tick >= 0):
            return step_towards(k, pos, ori, other, k.dish, interact=True)
        return step_towards(k, pos, ori, other, wait, interact=False)

    def observe(self, joint_actions: np.ndarray, result) -> None:
        served = (result.events.code == EV_SERVE_SOUP).any(axis=1)
        self._signalled[served] = False
        self._stood[served] = 0


__all__ = ["CLASSES", "CONVENTION", "Style", "draw_styles", "styles_of", "StylePool", "StylePartner", "SignalPartner",
           "PER_CLASS", "SPLIT_SIZES"]
