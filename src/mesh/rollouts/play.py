"""Playing games: G games at once on the batched engine, one agent with one partner.

Every time step is one :meth:`mesh.env.engine.Engine.step` for all games; both agents see the
engine's (G, 2, 96) features. :func:`play` returns the whole rollout (:class:`Rollout`);
:func:`summarise` gives its JSON summary (soups per game, reward, fluency means).

On a layout with hidden orders (``Layout.order_seer``) the games go through
:class:`mesh.env.orders.OrderedEngine`: the reward is by order, the seer's agent sees the order
appended to its features ((G, 2, 96 + kinds)), the other agent the 96 features alone, and a
game's orders are drawn from ``seed`` (the same for every agent: paired).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mesh.env.agent import Agent
from mesh.env.engine import Engine, StepResult
from mesh.env.events import EV_SERVE_SOUP, F_SERVE_REWARDED
from mesh.env.features import N_FEATURES, featurize
from mesh.env.layout import Layout, load_layout
from mesh.env.orders import OrderedEngine, with_order_features
from mesh.env.state import GameState
from mesh.rollouts.fluency import fluency_metrics
from mesh.threads import single_blas_thread

FLUENCY_KEYS = ("human_idle_s", "robot_idle_s", "concurrent_s", "functional_delay_s")


@dataclass
class Rollout:
    """One batch of games. Arrays are time-major: (H, G, 2) per chef, (H, G) per game."""

    layout: str
    agent_index: int
    actions: np.ndarray  # int8 joint actions
    codes: np.ndarray  # int8 event codes
    flags: np.ndarray  # uint8 event flags
    moved: np.ndarray  # bool: the step changed the chef's cell or facing
    rewards: np.ndarray  # float32 sparse reward per game per step
    # Hidden orders: (H, G) soups delivered that were the ordered soup / were not; None without orders.
    right: np.ndarray | None = None
    wrong: np.ndarray | None = None

    @property
    def soups(self) -> np.ndarray:
        """(G,) soups served (and rewarded) per game; with hidden orders, the ordered soups served."""
        if self.right is not None:
            return self.right.sum(axis=0).astype(np.int64)
        served = (self.codes == EV_SERVE_SOUP) & ((self.flags & F_SERVE_REWARDED) != 0)
        return served.sum(axis=(0, 2))

    @property
    def total_reward(self) -> np.ndarray:
        return self.rewards.sum(axis=0)


def play(agent: Agent, partner: Agent, layout: Layout | str, games: int, seed: int | None = None,
         agent_index: int = 0, horizon: int = 400, rules: str = "2019",
         on_step: Callable[[int, GameState, StepResult | None, np.ndarray | None], None] | None = None) -> Rollout:
    """``agent`` plays chef ``agent_index`` and ``partner`` the other, in ``games`` games of ``horizon`` steps.

    ``seed`` reseeds both agents' generators (agent: seed, partner: seed + 1) when given.
    ``on_step(t, state, result, orders)``, if given, is called once before the first step (``t = -1``,
    ``result`` None) and after every step (both agents have observed it) with the states after step
    ``t``, the engine's result of it and, on a kitchen with hidden orders, every game's current order
    (indices into the layout's order kinds; else None); :mod:`mesh.rollouts.watch` records frames with
    it. It must not change them.
    """
    if agent_index not in (0, 1):
        raise ValueError("agent_index must be 0 or 1.")
    eng = Engine(load_layout(layout) if isinstance(layout, str) else layout, rules=rules)
    lay = eng.layout
    ordered = lay.order_seer >= 0
    if ordered:
        eng = OrderedEngine(eng, seer=lay.order_seer, kinds=lay.order_kinds)
        state = eng.reset(games, seed=0 if seed is None else int(seed))
    else:
        state = eng.reset(games)
    if seed is not None:
        agent.rng = np.random.default_rng(seed)
        partner.rng = np.random.default_rng(seed + 1)
    agent.reset(lay, np.full(games, agent_index))
    partner.reset(lay, np.full(games, 1 - agent_index))
    obs = np.empty((games, 2, N_FEATURES), np.float32)
    joint = np.zeros((games, 2), np.int64)
    shape = (horizon, games, 2)
    actions, codes = np.zeros(shape, np.int8), np.zeros(shape, np.int8)
    flags, moved = np.zeros(shape, np.uint8), np.zeros(shape, bool)
    rewards = np.zeros((horizon, games), np.float32)
    right = np.zeros((horizon, games), np.int8) if ordered else None
    wrong = np.zeros((horizon, games), np.int8) if ordered else None
    with single_blas_thread():
        _loop(eng, lay, state, agent, partner, agent_index, horizon, rules, obs, joint, actions, codes, flags,
              moved, rewards, right, wrong, on_step)
    return Rollout(lay.name, agent_index, actions, codes, flags, moved, rewards, right, wrong)


def _loop(eng, lay, state, agent, partner, agent_index, horizon, rules, obs, joint, actions, codes, flags,
          moved, rewards, right, wrong, on_step) -> None:
    seer = lay.order_seer
    views = [obs, obs]
    if on_step is not None:
        on_step(-1, state, None, eng.orders if seer >= 0 else None)
    for t in range(horizon):
        featurize(lay, state, out=obs, rules=rules)
        if seer >= 0:  # the seer's agent also sees the order; the other the plain features
            views[seer] = with_order_features(obs, eng.orders, seer, eng.n_kinds)
        joint[:, agent_index] = agent.act(state, views[agent_index])
        joint[:, 1 - agent_index] = partner.act(state, views[1 - agent_index])
        pos, ori = state.pos.copy(), state.ori.copy()
        res = eng.step(state, joint, check=False)
        actions[t], codes[t], flags[t] = joint, res.events.code, res.events.flags
        moved[t] = (state.pos != pos) | (state.ori != ori)
        rewards[t] = res.reward
        if right is not None:
            right[t], wrong[t] = res.right, res.wrong
        agent.observe(joint, res)
        partner.observe(joint, res)
        if on_step is not None:
            on_step(t, state, res, eng.orders if seer >= 0 else None)


def summarise(roll: Rollout, agent_name: str, partner_name: str, fluency: bool = True) -> dict:
    """The JSON summary of a rollout (partner counted as the "human" for fluency)."""
    soups = roll.soups.astype(np.float64)
    g = len(soups)
    out = {"layout": roll.layout, "agent": agent_name, "partner": partner_name, "agent_index": roll.agent_index,
           "games": g, "horizon": int(roll.actions.shape[0]), "soups_mean": float(soups.mean()),
           "soups_sd": float(soups.std(ddof=1)) if g > 1 else 0.0,
           "reward_mean": float(roll.total_reward.mean())}
    if roll.wrong is not None:  # hidden orders: soups served that were not the ordered soup
        out["wrong_soups_mean"] = float(roll.wrong.sum(axis=0).mean())
    if fluency:
        human = 1 - roll.agent_index
        per = [fluency_metrics(roll.actions[:, i], roll.codes[:, i], human, moved=roll.moved[:, i]) for i in range(g)]
        for k in FLUENCY_KEYS:
            out[k] = float(np.mean([p[k] for p in per]))
    return out


def concat_rollouts(rolls: list[Rollout]) -> Rollout:
    """One rollout of all the games of several (same layout, position and horizon)."""
    first = rolls[0]
    cat = [np.concatenate([getattr(r, f) for r in rolls], axis=1)
           for f in ("actions", "codes", "flags", "moved", "rewards")]
    orders = [None, None] if first.right is None else [np.concatenate([getattr(r, f) for r in rolls], axis=1)
                                                        for f in ("right", "wrong")]
    return Rollout(first.layout, first.agent_index, *cat, *orders)
