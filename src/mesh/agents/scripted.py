"""A competent scripted cook ("greedy"): the study's stand-in partner until learned agents exist.

Each step, per game, it picks a target cell from what it holds and what the pots need, then takes
the action that lowers ``Layout.interact_cost`` to that target (interact once facing it):

* empty-handed: a dish (dispenser or counter) when more pots are cooking/ready than dishes are in
  play, else an onion (dispenser or counter) while some idle pot is not full; a full idle pot is
  started (newer rules);
* onion -> the nearest idle pot that is not full; dish -> the nearest cooking or ready pot;
  soup -> the nearest serving window.

A target it cannot reach (forced coordination) is handed over: the object goes onto the empty
counter that is cheapest for both chefs together. With probability ``epsilon`` it acts at random,
and after ``stuck_steps`` steps without moving while it wants to move it takes a random move.
"""

from __future__ import annotations

import numpy as np

from mesh.agents.registry import register
from mesh.env.agent import Agent
from mesh.env.layout import COUNTER, DISH_DISP, ONION_DISP, POT, SERVE, UNREACHABLE, Layout
from mesh.env.state import DISH, N_ACTIONS, NOTHING, ONION, SOUP, STAY, GameState

INTERACT = 5


class GreedyAgent(Agent):
    """Scripted onion-soup cook; see the module docstring."""

    name = "greedy"

    def __init__(self, seed: int | None = None, epsilon: float = 0.05, stuck_steps: int = 3):
        super().__init__(seed)
        self.epsilon = float(epsilon)
        self.stuck_steps = int(stuck_steps)
        self._last_pose = np.zeros(0, np.int64)
        self._stuck = np.zeros(0, np.int64)

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self._last_pose = np.full(self.n, -1, np.int64)
        self._stuck = np.zeros(self.n, np.int64)
        t = layout.terrain
        self._onion_disp = np.flatnonzero(t == ONION_DISP)
        self._dish_disp = np.flatnonzero(t == DISH_DISP)
        self._serve = np.flatnonzero(t == SERVE)
        self._pots = np.flatnonzero(t == POT)
        self._counters = np.flatnonzero(t == COUNTER)

    def act(self, state: GameState, obs=None) -> np.ndarray:
        if self.layout is None or self.n != state.n:
            raise RuntimeError("call reset(layout, index) for the right number of games before act().")
        out = np.empty(state.n, np.int64)
        for g in range(state.n):
            out[g] = self._act_one(state, g)
        return out

    def action_probs(self, state: GameState, obs=None) -> np.ndarray:
        """The distribution :meth:`act` draws each game's action from, without drawing: ``epsilon``
        spread over the 6 actions, the rest on the scripted choice (shared equally by the moves that
        tie for the cheapest path, and by the 4 moves when no move helps or the chef is stuck)."""
        if self.layout is None or self.n != state.n:
            raise RuntimeError("call reset(layout, index) for the right number of games before action_probs().")
        probs = np.full((state.n, N_ACTIONS), self.epsilon / N_ACTIONS)
        for g in range(state.n):
            choices = self._choices(state, g)
            probs[g, choices] += (1.0 - self.epsilon) / len(choices)
        return probs

    # -- one game -------------------------------------------------------------------------------
    def _choices(self, state: GameState, g: int) -> list[int]:
        """The actions :meth:`_act_one` picks from (equally likely) when it does not explore."""
        i = int(self.index[g])
        pos, ori = int(state.pos[g, i]), int(state.ori[g, i])
        pose = pos * 4 + ori
        target = self._target(state, g, i, pose)
        if target is None:
            return [STAY]
        cost = self.layout.interact_cost
        if cost[pose, target] == 1:
            return [INTERACT]
        costs = self._move_costs(state, g, i, pos, target)
        stuck = (self._stuck[g] + 1 if pose == self._last_pose[g] else 0) >= self.stuck_steps
        best = min(costs)
        if stuck or best >= int(cost[pose, target]):
            return [0, 1, 2, 3]
        return [a for a in range(4) if costs[a] == best]

    def _move_costs(self, state: GameState, g: int, i: int, pos: int, target: int) -> list[int]:
        """The path cost to ``target`` after each of the 4 moves (blocked by the other chef: no move)."""
        lay = self.layout
        other = int(state.pos[g, 1 - i])
        out = []
        for a in range(4):
            nxt = int(lay.move_to[pos * 4 + a])
            if nxt == other:
                nxt = pos
            out.append(int(lay.interact_cost[nxt * 4 + a, target]))
        return out

    def _pot_status(self, state: GameState, g: int):
        lay = self.layout
        idle_open, busy, full_idle = [], [], []
        for c in self._pots:
            n_on, n_tom, tick = (int(v) for v in state.soup[g, c])
            items = n_on + n_tom if state.obj[g, c] == SOUP else 0
            if state.obj[g, c] == SOUP and tick >= 0:
                busy.append(c)
                continue
            if items < 3:
                idle_open.append(c)
            else:
                full_idle.append(c)
        del lay
        return idle_open, busy, full_idle

    def _act_one(self, state: GameState, g: int) -> int:
        lay = self.layout
        i = int(self.index[g])
        pos, ori = int(state.pos[g, i]), int(state.ori[g, i])
        pose = pos * 4 + ori
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(0, 6))
        target = self._target(state, g, i, pose)
        if target is None:
            self._stuck[g] = 0
            self._last_pose[g] = pose
            return STAY
        cost = lay.interact_cost
        if cost[pose, target] == 1:
            self._stuck[g] = 0
            self._last_pose[g] = pose
            return INTERACT
        costs = self._move_costs(state, g, i, pos, target)
        best, best_cost = STAY, int(cost[pose, target])
        for a in self.rng.permutation(4):
            c = costs[a]
            if c < best_cost:
                best, best_cost = int(a), c
        self._stuck[g] = self._stuck[g] + 1 if pose == self._last_pose[g] else 0
        self._last_pose[g] = pose
        if best == STAY or self._stuck[g] >= self.stuck_steps:
            self._stuck[g] = 0
            return int(self.rng.integers(0, 4))
        return best

    def _nearest(self, pose: int, cells) -> int | None:
        cells = np.asarray(cells, dtype=np.int64)
        if cells.size == 0:
            return None
        costs = self.layout.interact_cost[pose, cells]
        k = int(np.argmin(costs))
        return None if costs[k] >= UNREACHABLE else int(cells[k])

    def _handover(self, state: GameState, g: int, i: int, pose: int) -> int | None:
        """The empty counter cheapest for both chefs, to pass an object across."""
        empty = self._counters[state.obj[g, self._counters] == NOTHING]
        if empty.size == 0:
            return None
        cost = self.layout.interact_cost
        other = int(state.pos[g, 1 - i]) * 4 + int(state.ori[g, 1 - i])
        mine, theirs = cost[pose, empty], cost[other, empty]
        ok = (mine < UNREACHABLE) & (theirs < UNREACHABLE)
        if not ok.any():
            ok = mine < UNREACHABLE
        if not ok.any():
            return None
        total = np.where(ok, mine + theirs, 1 << 30)
        return int(empty[int(np.argmin(total))])

    def _objects_on_counters(self, state: GameState, g: int, code: int) -> np.ndarray:
        return self._counters[state.obj[g, self._counters] == code]

    def _target(self, state: GameState, g: int, i: int, pose: int) -> int | None:
        held = int(state.held[g, i])
        idle_open, busy, full_idle = self._pot_status(state, g)
        if held in (ONION, DISH, SOUP):
            goals = {ONION: idle_open, DISH: busy, SOUP: self._serve}[held]
            t = self._nearest(pose, goals)
            if t is None and len(goals):
                t = self._handover(state, g, i, pose)
            return t
        if held != NOTHING:  # a tomato: put it down
            return self._handover(state, g, i, pose)
        if full_idle:
            t = self._nearest(pose, full_idle)
            if t is not None:
                return t
        cost = self.layout.interact_cost
        other = int(state.pos[g, 1 - i]) * 4 + int(state.ori[g, 1 - i])
        counter_dishes = self._objects_on_counters(state, g, DISH)
        shared = (cost[pose, counter_dishes] < UNREACHABLE) & (cost[other, counter_dishes] < UNREACHABLE)
        dishes = int((state.held[g] == DISH).sum() + shared.sum())
        if len(busy) > dishes:
            src = np.concatenate([self._dish_disp, self._objects_on_counters(state, g, DISH)])
            t = self._nearest(pose, src)
            if t is not None:
                return t
        soups = self._objects_on_counters(state, g, SOUP)
        t = self._nearest(pose, soups)
        if t is not None:
            return t
        if idle_open:
            src = np.concatenate([self._onion_disp, self._objects_on_counters(state, g, ONION)])
            return self._nearest(pose, src)
        return None


def _factory(layout: Layout, arg: str | None = None, seed: int | None = None, **kw) -> GreedyAgent:
    eps = float(arg) if arg else float(kw.get("epsilon", 0.05))
    return GreedyAgent(seed=seed, epsilon=eps)


register("greedy", _factory, form="[<epsilon>]")
