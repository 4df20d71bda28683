"""Games watched step by step: every state, the agent's belief and the policy it acted with, per game.

:func:`watch` plays an agent with a partner by name exactly as ``mesh evaluate`` does (the same agents,
seeds and games, on :func:`mesh.rollouts.play.play`) and records what a viewer is shown: the states
after every step (the frames), the agent's own belief over its partner's strategy (an agent with a
``belief_trace``: MESH and its variants), which of its policies chose the action (MESH-adapt's
``chosen``), and who each game's partner is (a population partner: its member and, for a ground-truth
pool, the member's class label). ``on_step(t, watched)`` lets a display follow the games while they run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mesh.agents.library import load
from mesh.agents.members import assign_games
from mesh.env.agent import Agent
from mesh.env.engine import StepResult
from mesh.env.events import EV_SERVE_SOUP, F_SERVE_REWARDED
from mesh.env.layout import load_layout
from mesh.env.state import GameState
from mesh.rollouts.play import Rollout, play, summarise

STEP_S = 0.15  # seconds per step in the study's game (docs/fluency.md), for the time axes


@dataclass
class Watched:
    """G games of ``agent_name`` with ``partner_name``, step by step (arrays time-major)."""

    layout: str
    agent_name: str
    partner_name: str
    agent_index: int
    horizon: int
    members: list[str]  # each game's partner: the population member, else the partner's name
    labels: list[int | None]  # each game's partner class (a ground-truth pool), else None
    states: list[GameState] = field(default_factory=list)  # T + 1 batches of the G games
    soups: list[np.ndarray] = field(default_factory=list)  # (G,) soups so far after every step
    belief_rows: list[np.ndarray] = field(default_factory=list)  # (G, K) belief after every step
    chosen_rows: list[np.ndarray] = field(default_factory=list)  # (G,) policy index at every step
    policy_names: list[str] | None = None  # the agent's policies (MESH-adapt), by index
    rollout: Rollout | None = None
    strategies: list[str] | None = None  # names of the belief's strategies (default ``strategy k``)
    classes: list[str] | None = None  # names of the partners' labels (a ground-truth pool's classes)
    order_kinds: list[str] | None = None  # a kitchen with hidden orders: its order kinds (onion, tomato)
    order_rows: list[np.ndarray] = field(default_factory=list)  # (G,) current order after every step

    def order(self, game: int, t: int) -> str | None:
        """The order of game ``game`` after ``t`` steps (hidden from the agent), or None without orders."""
        if self.order_kinds is None or not self.order_rows:
            return None
        return self.order_kinds[int(self.order_rows[min(t, len(self.order_rows) - 1)][game])]

    @property
    def games(self) -> int:
        return len(self.members)

    @property
    def steps(self) -> int:
        """Steps played so far."""
        return len(self.states) - 1

    @property
    def beliefs(self) -> np.ndarray | None:
        """(T + 1, G, K) belief over the partner's strategy (row 0: before the first step), or None."""
        return np.stack(self.belief_rows) if self.belief_rows else None

    @property
    def chosen(self) -> np.ndarray | None:
        """(T, G) index into :attr:`policy_names` of the policy that acted at every step, or None."""
        return np.stack(self.chosen_rows) if self.chosen_rows else None

    def strategy_names(self) -> list[str]:
        """The K names of the belief's strategies: :attr:`strategies` where given, else ``strategy k``."""
        k = 0 if not self.belief_rows else self.belief_rows[0].shape[1]
        names = list(self.strategies or [])
        return [names[j] if j < len(names) else f"strategy {j}" for j in range(k)]

    def partner_title(self, game: int) -> str:
        """``gt:server4 (server)``: the game's partner and, where known and named, its class."""
        label = self.labels[game]
        if label is None or self.classes is None or label >= len(self.classes):
            return self.members[game]
        return f"{self.members[game]} ({self.classes[label]})"

    def game_summary(self, game: int) -> dict:
        """:func:`mesh.rollouts.play.summarise` of one game (soups, reward, fluency), its partner named."""
        if self.rollout is None:
            raise ValueError("the games have not been played yet.")
        r = self.rollout
        one = Rollout(r.layout, r.agent_index, *(None if getattr(r, f) is None else getattr(r, f)[:, game : game + 1]
                                                 for f in ("actions", "codes", "flags", "moved", "rewards", "right", "wrong")))
        row = summarise(one, self.agent_name, self.members[game])
        row["label"] = self.labels[game]
        return row


def _members(partner: Agent, games: int) -> tuple[int, list[str], list[int | None]]:
    """(games to play, each game's partner name, each game's partner label): a population partner (a
    ground-truth pool, ``h_population``, the hidden-order testbed's ``signal:<split>``) plays ``games``
    games with every member (as ``mesh evaluate`` does), any other ``games`` games."""
    if not hasattr(partner, "games_per_member"):
        return games, [partner.name] * games, [None] * games
    partner.games_per_member = games
    pop = partner.population
    n = games * len(pop)
    assign = getattr(partner, "assign", None)
    index = assign(n) if callable(assign) else assign_games(n, len(pop), games)
    names = list(pop.names)
    labels = getattr(pop, "labels", None)
    return n, [names[j] for j in index], [None if labels is None else int(labels[j]) for j in index]


def watch(agent_name: str, partner_name: str, layout: str, games: int = 1, seed: int = 0, agent_index: int = 0,
          horizon: int = 400, protocol: str = "train", train_seed: int = 0, action_rule: str | None = None,
          strategies: list[str] | None = None, classes: list[str] | None = None, belief: bool = True,
          on_step: Callable[[int, Watched], None] | None = None) -> Watched:
    """Play ``agent_name`` (chef ``agent_index``) with ``partner_name`` and record every step.

    The agents are built and seeded as :func:`mesh.evaluate.harness.evaluate` builds them for one
    training seed, so the games are those ``mesh evaluate --games G --seed S`` plays; a population
    partner (``gt:test``, ``h_population``, ``signal:test``) plays ``games`` games with each member.
    The belief is whatever the agent's ``beliefs()`` returns after each step (MESH and its variants,
    the testbed's adaptive cooks; None: it keeps none), unless ``belief`` is False (an agent that keeps
    one it does not act on, such as the testbed's coin-tossing cook). ``strategies`` and ``classes`` name the
    belief's strategies and the partners' labels (:attr:`Watched.strategies`, :attr:`Watched.classes`).
    ``on_step(t, watched)`` is called after every step ``t`` (``t = -1``: the start).
    """
    lay = load_layout(layout)
    agent = load(agent_name, lay, protocol=protocol, seed=seed, train_seed=train_seed, action_rule=action_rule)
    partner = load(partner_name, lay, protocol=protocol, seed=seed + 1, train_seed=train_seed)
    n, members, labels = _members(partner, games)
    committing = getattr(agent, "rule", None) == "commit" and hasattr(agent, "chosen")  # MESH-adapt's rule
    w = Watched(lay.name, agent_name, partner_name, agent_index, members=members, labels=labels,
                policy_names=[p.name for p in agent.policies] if committing else None,
                horizon=horizon, strategies=strategies, classes=classes,
                order_kinds=list(lay.order_kinds) if lay.order_seer >= 0 else None)

    def record(t: int, state: GameState, res: StepResult | None, orders: np.ndarray | None) -> None:
        if orders is not None:
            w.order_rows.append(np.asarray(orders, np.int64).copy())
        if res is None:  # the start
            w.states.append(state.copy())
            w.soups.append(np.zeros(n, np.int64))
        else:
            if getattr(res, "right", None) is not None:  # hidden orders: the ordered soups count (as Rollout.soups)
                served = np.asarray(res.right, np.int64)
            else:
                served = ((res.events.code == EV_SERVE_SOUP) & ((res.events.flags & F_SERVE_REWARDED) != 0)).sum(axis=1)
            w.states.append(state.copy())
            w.soups.append(w.soups[-1] + served)
            now = agent.beliefs() if belief else None
            if now is not None:
                now = np.asarray(now, np.float64).reshape(n, -1).copy()
                if not w.belief_rows:  # before the first step: the prior, even over the strategies
                    w.belief_rows.append(np.full_like(now, 1.0 / now.shape[1]))
                w.belief_rows.append(now)
            if w.policy_names is not None:
                w.chosen_rows.append(np.asarray(agent.chosen, np.int64).copy())
        if on_step is not None:
            on_step(t, w)

    w.rollout = play(agent, partner, lay, n, seed=seed + 7919 * agent_index, agent_index=agent_index,
                     horizon=horizon, on_step=record)
    return w


__all__ = ["Watched", "watch", "STEP_S"]
