"""Team data on the handover kitchens, and MESH's belief over the strategies found in it.

:func:`team_games` plays every partner of a split with a teammate cook (by default the scripted
``coin`` cook, which knows no convention, so each partner both uses and clears onions) and keeps,
per game, what a lab would log: the partner's features and actions, and every onion the partner took
off the divider as a symbol of the extended subtask alphabet (:data:`SYMBOLS`: which counter, used
or cleared away) and the team's IRL event features per step. :class:`HandoverDataBelief` is Algorithm 2's belief with a BC model of the partner
per found strategy as its human models: the log-likelihood of the partner's moves under each.
"""

from __future__ import annotations

import numpy as np

from mesh.env.agent import Agent
from mesh.env.engine import Engine
from mesh.env.features import N_FEATURES, featurize
from mesh.env.layout import load_layout
from mesh.experiments.hidden.data import TeamGames
from mesh.experiments.hidden.handover.belief import HandoverTracker
from mesh.experiments.hidden.handover.cooks import HandoverCook
from mesh.experiments.hidden.handover.kitchens import COOK, PARTNER, HandoverKitchen, kitchen
from mesh.experiments.hidden.handover.partners import HandoverPartner, styles_of
from mesh.learn.irl_features import event_features
from mesh.policies.bc import BCPolicy

COUNTERS = ("top", "bottom", "other")
SYMBOLS = tuple(f"{c}-{'used' if u else 'cleared'}" for c in COUNTERS for u in (True, False))
FLOOR = 1e-6  # the least probability a model gives an observed move (a partner's random action)


def symbol(counter: int, used: bool) -> int:
    """The index in :data:`SYMBOLS` of an onion taken from ``counter`` (0 top, 1 bottom, 2 other)."""
    return counter * 2 + (0 if used else 1)


def team_games(layout: str, split: str = "train", games_per_partner: int = 10, seed: int = 0,
               teammate: Agent | None = None, horizon: int = 400) -> TeamGames:
    """Every partner of ``split`` for ``games_per_partner`` games of ``horizon`` steps with ``teammate``."""
    lay = load_layout(layout)
    styles = styles_of(split)
    partner = HandoverPartner(styles, seed=seed + 1, games_per_member=games_per_partner, name=f"handover:{split}")
    cook = teammate if teammate is not None else HandoverCook("coin", seed=seed)
    n = games_per_partner * len(styles)
    eng = Engine(lay)
    state = eng.reset(n)
    cook.reset(lay, COOK, n)
    partner.reset(lay, PARTNER, n)
    tracker = HandoverTracker(kitchen(layout))
    tracker.reset(n)
    seqs: list[list[int]] = [[] for _ in range(n)]
    obs_log, act_log, feat_log = [], [], []
    joint = np.zeros((n, 2), np.int64)
    for _ in range(horizon):
        obs = featurize(lay, state)
        joint[:, COOK] = cook.act(state, obs)
        joint[:, PARTNER] = partner.act(state, obs)
        obs_log.append(obs[:, PARTNER].copy())
        act_log.append(joint[:, PARTNER].copy())
        res = eng.step(state, joint, check=False)
        feat_log.append(event_features(res.events.code, res.events.flags).sum(axis=1))
        for g, counter, used in tracker.update(state, res):
            seqs[g].append(symbol(counter, used))
        cook.observe(joint, res)
        partner.observe(joint, res)
    members = partner.game_members
    return TeamGames(layout, [styles[j].name for j in members], np.asarray([styles[j].label for j in members]),
                     seqs, np.concatenate(obs_log), np.concatenate(act_log), np.tile(np.arange(n), horizon),
                     np.stack(feat_log, axis=1))


class HandoverDataBelief:
    """The belief over found strategies in N games: the partner's moves scored under each BC model."""

    def __init__(self, kitchen: HandoverKitchen, models: list[BCPolicy]):
        self.kitchen, self.models = kitchen, list(models)
        self.reset(0)

    def reset(self, n: int) -> None:
        self.log_belief = np.zeros((n, len(self.models)))
        self._x: np.ndarray | None = None

    def see(self, obs: np.ndarray) -> None:
        """The features of the step about to be played ((N, 2, 96) as the cook sees them)."""
        self._x = np.asarray(obs[:, PARTNER, :N_FEATURES], np.float32)

    def update(self, state, result, joint: np.ndarray | None = None) -> None:
        if joint is None or self._x is None:
            return
        n = self._x.shape[0]
        a = np.asarray(joint)[:, PARTNER]
        for j, model in enumerate(self.models):
            p = model.probs(self._x)[np.arange(n), a]
            self.log_belief[:, j] += np.log(np.maximum(p, FLOOR))

    def probs(self) -> np.ndarray:
        lb = self.log_belief
        b = np.exp(lb - lb.max(axis=1, keepdims=True))
        return b / b.sum(axis=1, keepdims=True)


__all__ = ["team_games", "SYMBOLS", "symbol", "HandoverDataBelief", "COUNTERS"]
