"""Handover partners: each takes onions from one handover counter only, its class's convention.

A partner (chef 1 on a handover kitchen, :mod:`mesh.experiments.hidden.handover.kitchens`) waits at
home. When an onion has lain on *its* handover counter (``top`` for class ``top-taker``, ``bottom``
for ``bottom-taker``) for ``react`` steps it fetches it and puts it into a pot (top pot first); an
onion on any other counter of the divider it leaves there for ``patience`` steps, then clears it
away onto one of its own counters, where it stays (a wasted onion); once those are full it leaves
misplaced onions where they lie. When a pot cooks it fetches a
dish, plates the soup and serves it. The two classes are mirror images, and once an onion has been
taken nothing on the board says from which counter: the cook must remember.

A *style* varies everything but the convention (:func:`draw_styles`): how soon it reacts, how
patient it is with a misplaced onion, when it fetches a dish, how often it idles and how often it
acts at random; the i-th style of each class plays alike (one draw). Styles are split train /
validation / test by style (:data:`SPLIT_SIZES`, as the signalling partners).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mesh.env.events import EV_PICKUP_ONION_COUNTER
from mesh.env.layout import Layout
from mesh.env.state import DISH, N_ACTIONS, NOTHING, ONION, SOUP, STAY, GameState
from mesh.experiments.hidden.handover.kitchens import PARTNER, HandoverKitchen, kitchen, nearest
from mesh.experiments.hidden.kitchens import step_towards
from mesh.experiments.hidden.partners import SPLIT_SIZES, StylePartner

CLASSES = ("top-taker", "bottom-taker")  # class c takes onions from handover counter c only
PER_CLASS = 30
STYLE_SEED = 32


@dataclass(frozen=True)
class Style:
    """One handover partner: its class (the convention) and how it plays otherwise."""

    name: str
    label: int  # index into CLASSES
    split: str
    react: int  # steps an onion lies on its counter before it goes for it
    patience: int  # steps a misplaced onion lies on the divider before it clears it away
    dish_early: bool  # fetches a dish while the soup cooks (else once it is ready)
    idle: float  # probability of standing still in a step
    epsilon: float  # probability of a random action in a step

    def to_dict(self) -> dict:
        return asdict(self)


def draw_styles(per_class: int = PER_CLASS, seed: int = STYLE_SEED) -> list[Style]:
    """``per_class`` styles of each class, the i-th of every class alike but for the convention."""
    rng = np.random.default_rng(seed)
    splits = [s for s, n in SPLIT_SIZES.items() for _ in range(n)]
    if len(splits) != per_class:
        raise ValueError(f"split sizes {SPLIT_SIZES} do not add up to {per_class} styles per class")
    draws = [dict(react=int(rng.integers(0, 5)), patience=int(rng.integers(0, 5)),
                  dish_early=bool(rng.random() < 0.5), idle=round(float(rng.uniform(0.0, 0.12)), 3),
                  epsilon=round(float(rng.uniform(0.0, 0.04)), 3)) for _ in range(per_class)]
    seen: dict[str, int] = {}
    names = []
    for split in splits:
        names.append(f"{split}{seen.get(split, 0)}")
        seen[split] = seen.get(split, 0) + 1
    return [Style(name=f"{cls}-{names[i]}", label=label, split=splits[i], **draws[i])
            for label, cls in enumerate(CLASSES) for i in range(per_class)]


def styles_of(split: str | None = None) -> list[Style]:
    """The pool's styles, or those of one split (``train``, ``validation``, ``test``)."""
    styles = draw_styles()
    return styles if split is None else [s for s in styles if s.split == split]


def pot_state(state: GameState, g: int, pot: int) -> tuple[int, int]:
    """(items, cooking tick) of ``pot`` in game g (tick -1: not cooking; an empty pot holds 0)."""
    if int(state.obj[g, pot]) == NOTHING:
        return 0, -1
    a, b, t = (int(v) for v in state.soup[g, pot])
    return a + b, t


class HandoverPartner(StylePartner):
    """The handover partner (a :class:`mesh.experiments.hidden.partners.StylePartner`); ``switch_at``:
    the step at which every partner swaps its counter."""

    name = "handover"

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self.k: HandoverKitchen = kitchen(layout.name)
        st = self._deal()
        self._react = np.array([s.react for s in st], np.int64)
        self._patience = np.array([s.patience for s in st], np.int64)
        self._dish_early = np.array([s.dish_early for s in st], bool)
        self._age = np.zeros((self.n, len(self.k.divider)), np.int64)  # steps an onion has lain on each
        self._discard = np.zeros(self.n, bool)  # the onion in hand is to be cleared away

    def own_counter(self, g: int) -> int:
        """The handover counter the partner of game g takes onions from now."""
        return self.k.handover[int(self._label[g]) ^ int(self._switched)]

    def _ages(self, state: GameState) -> np.ndarray:
        on = state.obj[:, list(self.k.divider)] == ONION
        return np.where(on, self._age + 1, 0)

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        """The distribution :meth:`act` draws from (computed without advancing the script)."""
        if self.layout is None or self.n != state.n:
            raise RuntimeError("call reset(layout, index) for the right number of games before action_probs().")
        age = self._ages(state)
        picks = [self._act_one(state, g, age[g]) for g in range(state.n)]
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
        self._age = self._ages(state)
        u = self.rng.random((state.n, 2))
        out = np.empty(state.n, np.int64)
        for g in range(state.n):
            if u[g, 0] < self._eps[g]:
                out[g] = int(self.rng.integers(0, N_ACTIONS))
            elif u[g, 1] < self._idle[g]:
                out[g] = STAY
            else:
                out[g] = self._act_one(state, g, self._age[g])
        self._t += 1
        return out

    def _accepting(self, state: GameState, g: int) -> list[int]:
        """Pots that take an onion now, fullest first (ties: the top one)."""
        k = self.k
        pots = [(p, *pot_state(state, g, p)) for p in k.pots]
        return [p for p, items, tick in sorted(pots, key=lambda r: -r[1]) if tick < 0 and items < 3]

    def _act_one(self, state: GameState, g: int, age: np.ndarray) -> int:
        k, i = self.k, int(self.index[g])
        pos, ori, other = int(state.pos[g, i]), int(state.ori[g, i]), int(state.pos[g, 1 - i])
        held = int(state.held[g, i])
        cook = int(k.layout.cook_time[3, 0])
        ticks = [pot_state(state, g, p)[1] for p in k.pots]
        ready = [p for p, t in zip(k.pots, ticks, strict=True) if t >= cook]
        cooking = any(t >= 0 for t in ticks)
        if held == SOUP:
            return step_towards(k, pos, ori, other, nearest(k, pos, ori, k.serves), interact=True)
        if held == DISH:
            if ready:
                return step_towards(k, pos, ori, other, nearest(k, pos, ori, ready), interact=True)
            return step_towards(k, pos, ori, other, k.home, interact=False)
        if held == ONION:
            if self._discard[g]:
                free = [c for c in k.discard if int(state.obj[g, c]) == NOTHING]
                if free:
                    return step_towards(k, pos, ori, other, free[0], interact=True)
            pots = self._accepting(state, g)
            if pots:
                return step_towards(k, pos, ori, other, pots[0], interact=True)
            return step_towards(k, pos, ori, other, k.home, interact=False)
        if held != NOTHING:  # anything else (a random pick-up): put it back down where it stands
            return STAY
        own = self.own_counter(g)
        j_own = k.divider.index(own)
        if age[j_own] > self._react[g] and self._accepting(state, g):
            return step_towards(k, pos, ori, other, own, interact=True)
        room = any(int(state.obj[g, c]) == NOTHING for c in k.discard)
        stale = [c for j, c in enumerate(k.divider) if c != own and age[j] > self._patience[g]] if room else []
        if stale:
            return step_towards(k, pos, ori, other, stale[0], interact=True)
        if ready or (cooking and self._dish_early[g]):
            return step_towards(k, pos, ori, other, nearest(k, pos, ori, k.dishes), interact=True)
        return step_towards(k, pos, ori, other, k.home, interact=False)

    def observe(self, joint_actions: np.ndarray, result) -> None:
        code, cell = result.events.code, result.events.cell
        for g in range(self.n):
            i = int(self.index[g])
            if code[g, i] == EV_PICKUP_ONION_COUNTER:
                c = int(cell[g, i])
                self._discard[g] = c in self.k.divider and c != self.own_counter(g)
            elif code[g, i] != 0 and code[g, i] != 1:
                self._discard[g] = False


__all__ = ["CLASSES", "Style", "draw_styles", "styles_of", "HandoverPartner", "PER_CLASS", "PARTNER", "pot_state"]
