"""Replay verification: the engine must reproduce every recorded transition of the human trials.

A trial with hidden orders (imported from a study that had them, ``Trial.orders``) is also replayed
through the order layer (:class:`mesh.env.orders.OrderedEngine`, seeded as the game was): its orders
must be the recorded order of every step, and its rewards by order the recorded rewards.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mesh.data.trials import Trial
from mesh.env.engine import Engine, StepResult
from mesh.env.events import EV_SERVE_SOUP
from mesh.env.orders import OrderedEngine
from mesh.env.state import GameState

_COMPARED = ("pos", "ori", "held", "held_soup", "obj", "soup")


@dataclass
class TrialReplay:
    """Per-transition results of replaying one trial: the engine's next states, rewards and events."""

    trial: Trial
    next_states: GameState  # engine's T next states
    result: StepResult  # engine's T rewards and events (copied)
    state_match: np.ndarray  # (T,) bool: engine next state == recorded next state
    reward_match: np.ndarray  # (T,) bool: engine reward == 4 x recorded reward (20 vs 5 per soup)
    # hidden orders only (else None): the order replayed from the game's seed == the recorded one
    order_match: np.ndarray | None = None  # (T,) bool


def replay_trial(trial: Trial, engine: Engine | None = None) -> TrialReplay:
    """Step every recorded state with its recorded joint action, all T transitions as one batch."""
    engine = engine or Engine(trial.layout_obj, rules="2019")
    T = trial.n_steps
    cur = trial.states.select(np.arange(T))
    rec_next = trial.states.select(np.arange(1, T + 1))
    res = engine.step(cur, trial.actions.astype(np.int64))
    result = StepResult(res.reward.copy(), res.events.copy())
    ok = np.ones(T, dtype=bool)
    for name in _COMPARED:
        a = getattr(cur, name).reshape(T, -1)
        b = getattr(rec_next, name).reshape(T, -1)
        ok &= (a == b).all(axis=1)
    order_ok = None
    if trial.orders is not None:  # rewards by order: 20 per soup that was the ordered one, else 0
        result.reward, order_ok = order_replay(trial)
    reward_ok = np.isclose(result.reward, 4.0 * trial.recorded_reward)
    return TrialReplay(trial, cur, result, ok, reward_ok, order_ok)


def order_replay(trial: Trial) -> tuple[np.ndarray, np.ndarray]:
    """Each recorded step of a trial with hidden orders through the order layer: (T,) rewards by order
    (20 per ordered soup served, the 2019 scale) and (T,) whether the layer's order was the recorded
    one. With the game's seed the layer draws the orders as the game did; without it, each step's
    order is set to the recorded one (the rewards are then checked, the draws are not)."""
    eng = OrderedEngine(Engine(trial.layout_obj, rules="2019"), seer=trial.order_seer, kinds=trial.order_kinds,
                        value=20.0)
    eng.reset(1, seed=trial.order_seed or 0)
    T = trial.n_steps
    reward = np.zeros(T, np.float32)
    match = np.zeros(T, bool)
    for t in range(T):
        match[t] = int(eng.orders[0]) == int(trial.orders[t])
        if trial.order_seed is None:
            eng.orders[0] = trial.orders[t]
        s = trial.states.select(t)
        reward[t] = eng.step(s, trial.actions[t : t + 1].astype(np.int64), check=False).reward[0]
    return reward, match


def chained_replay_matches(trial: Trial) -> bool:
    """Replay from the start state alone (no recorded states fed back): does every state match?"""
    engine = Engine(trial.layout_obj, rules="2019")
    s = trial.start_state()
    for t in range(trial.n_steps):
        engine.step(s, trial.actions[t : t + 1].astype(np.int64))
        rec = trial.states.select(t + 1)
        if any(not np.array_equal(getattr(s, f), getattr(rec, f)) for f in _COMPARED):
            return False
    return True


def verify(trials: list[Trial], chained: bool = False, progress: Callable[[], None] | None = None) -> dict:
    """Counts over all trials: transitions, matched states and rewards, serve counts vs score
    (``progress()`` is called after each trial)."""
    out = {"trials": 0, "transitions": 0, "matched": 0, "reward_matched": 0, "serve_count_matches_score": 0}
    per_split: dict[str, dict[str, int]] = {}
    failures = []
    chain_ok = 0
    for tr in trials:
        rep = replay_trial(tr)
        serves = int((rep.result.events.code == EV_SERVE_SOUP).sum())
        out["trials"] += 1
        out["transitions"] += tr.n_steps
        out["matched"] += int(rep.state_match.sum())
        out["reward_matched"] += int(rep.reward_match.sum())
        if tr.orders is not None:  # served soups that were the ordered one
            serves = int(round(float(rep.result.reward.sum()) / 20.0))
            out["order_steps"] = out.get("order_steps", 0) + tr.n_steps
            out["order_matched"] = out.get("order_matched", 0) + int(rep.order_match.sum())
        out["serve_count_matches_score"] += int(serves * 5 == tr.score)
        sp = per_split.setdefault(tr.split, {"trials": 0, "transitions": 0, "matched": 0, "reward_matched": 0})
        sp["trials"] += 1
        sp["transitions"] += tr.n_steps
        sp["matched"] += int(rep.state_match.sum())
        sp["reward_matched"] += int(rep.reward_match.sum())
        good = rep.state_match & rep.reward_match & (True if rep.order_match is None else rep.order_match)
        if not good.all():
            bad = int(np.flatnonzero(~good)[0])
            failures.append({"trial_id": tr.trial_id, "first_mismatch_step": bad})
        if chained:
            chain_ok += chained_replay_matches(tr)
        if progress is not None:
            progress()
    out["per_split"] = per_split
    out["failures"] = failures
    if chained:
        out["chained_trials_matched"] = chain_ok
    return out
