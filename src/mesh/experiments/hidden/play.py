"""One cell of the testbed's evaluation: a cook with one family's partners, game by game.

:func:`play_cell` plays ``games`` games per partner of a split (one seed per PPO training seed, the
same games for every cook: the orders and the partners' random streams follow the seed) and keeps,
per game, the partner's class, the soups that paid and those that did not, and which class the
cook's belief names at a few steps (:data:`CHECKPOINTS`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mesh.env.agent import Agent
from mesh.env.layout import Layout, load_layout
from mesh.experiments.hidden.agents import SWITCH_AT, partner
from mesh.experiments.hidden.family import family_of
from mesh.rollouts.play import play

CHECKPOINTS = (25, 50, 100, 200, 400)


class Watched(Agent):
    """An agent as it is, with the class it plays (``choice()``) kept at the checkpoints."""

    def __init__(self, inner: Agent, checkpoints=CHECKPOINTS):
        super().__init__(None)
        self.inner, self.checkpoints = inner, tuple(checkpoints)
        self.name = getattr(inner, "name", "agent")

    @property
    def rng(self):
        return self.inner.rng

    @rng.setter
    def rng(self, value) -> None:
        if hasattr(self, "inner"):
            self.inner.rng = value

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self.inner.reset(layout, index, n)
        self.t, self.chosen = 0, {}

    def act(self, state, obs):
        return self.inner.act(state, obs)

    def action_probs(self, state, obs):
        return self.inner.action_probs(state, obs)

    def observe(self, joint_actions, result) -> None:
        self.inner.observe(joint_actions, result)
        self.t += 1
        if self.t in self.checkpoints and hasattr(self.inner, "choice"):
            self.chosen[self.t] = np.asarray(self.inner.choice(), np.int64).copy()

    def beliefs(self):
        return self.inner.beliefs()


@dataclass
class Cell:
    """Per game (seeds concatenated): partner class, paid and unpaid soups, the class named at checkpoints."""

    labels: np.ndarray
    partners: list[str]
    soups: np.ndarray
    wrong: np.ndarray
    chosen: dict[int, np.ndarray]  # checkpoint -> (games,) class played (empty without a belief)
    seconds: float


def play_cell(layout: str, make: Callable[[Layout, int], Agent], split: str = "test", games: int = 10,
              seeds=(0, 1, 2), switch: bool = False, class_of: Callable[[np.ndarray], np.ndarray] | None = None) -> Cell:
    """``make(layout, seed)`` (a fresh cook per seed; ``seed`` is also its PPO training seed) against
    every partner of ``split`` for ``games`` games each, per seed; ``switch``: partners that swap
    their convention at step :data:`SWITCH_AT`; ``class_of``: maps the cook's choice to a class
    (a found strategy to the class of most of its partners)."""
    lay = load_layout(layout)
    labels, names, soups, wrong, chosen = [], [], [], [], {}
    t0 = time.perf_counter()
    for seed in seeds:
        mate = partner(split, lay, seed=seed + 1, switch_at=SWITCH_AT if switch else None)
        mate.games_per_member = games
        cook = Watched(make(lay, seed))
        if hasattr(cook.inner, "partner"):
            cook.inner.partner = mate  # the oracle reads the partners' true classes
        roll = play(cook, mate, lay, games * len(mate.population), seed=seed, agent_index=family_of(layout).cook_seat)
        labels.append(np.asarray(mate.population.labels, np.int64)[mate.game_members])  # before any switch
        names += [mate.population.styles[j].name for j in mate.game_members]
        soups.append(roll.soups)
        wrong.append(roll.wrong.sum(axis=0) if roll.wrong is not None else np.zeros(roll.soups.shape, np.int64))
        for t, c in cook.chosen.items():
            chosen.setdefault(t, []).append(c if class_of is None else class_of(c))
    return Cell(np.concatenate(labels), names, np.concatenate(soups).astype(np.float64),
                np.concatenate(wrong).astype(np.float64), {t: np.concatenate(v) for t, v in chosen.items()},
                time.perf_counter() - t0)


def step_cost(layout: str, make: Callable[[Layout, int], Agent], steps: int = 400) -> float:
    """Milliseconds per step of one game for the cook ``make(layout, 0)`` (act and observe, partner excluded)."""
    lay = load_layout(layout)
    cook = make(lay, 0)
    mate = partner("test", lay, seed=1)
    if hasattr(cook, "partner"):
        cook.partner = mate
    timed = _Timed(cook)
    play(timed, mate, lay, 1, seed=0, horizon=steps, agent_index=family_of(layout).cook_seat)
    return 1000.0 * timed.seconds / steps


class _Timed(Watched):
    def __init__(self, inner: Agent):
        super().__init__(inner, ())
        self.seconds = 0.0

    def act(self, state, obs):
        t0 = time.perf_counter()
        out = self.inner.act(state, obs)
        self.seconds += time.perf_counter() - t0
        return out

    def observe(self, joint_actions, result) -> None:
        t0 = time.perf_counter()
        self.inner.observe(joint_actions, result)
        self.seconds += time.perf_counter() - t0


__all__ = ["CHECKPOINTS", "Cell", "Watched", "play_cell", "step_cost"]
