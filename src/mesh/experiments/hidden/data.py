"""Team data on the hidden-order kitchens, as a lab would log it: per game the soups and the seer's moves.

:func:`team_games` plays every partner of a split with a teammate cook (by default the scripted
``coin`` cook, which knows no convention and so makes soups that pay and soups that do not) and
keeps, per game, what a study records: the partner's features (with the order it saw) and actions,
and every served soup as a symbol of the extended subtask alphabet (:data:`SOUP_SYMBOLS`): the
signal cell the partner stood on before the soup was started, the soup's ingredient and whether it
paid, and the team's IRL event features per step (:data:`mesh.learn.irl_features.FEATURE_NAMES`,
an ingredient counted only where it is the ordered one, as the training reward reads the events).
Nothing here reads a partner's label except to score recognition against it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mesh.env.agent import Agent
from mesh.env.features import featurize
from mesh.env.layout import load_layout
from mesh.env.orders import OrderedEngine, with_order_features
from mesh.experiments.hidden.belief import SoupTracker
from mesh.experiments.hidden.cooks import SignalCook
from mesh.experiments.hidden.kitchens import COOK, SEER, kitchen
from mesh.experiments.hidden.partners import SignalPartner, styles_of
from mesh.learn.games import ingredients_by_order
from mesh.learn.irl_features import event_features

SIGNALS = ("left", "right", "none")
KINDS = ("onion", "tomato")
SOUP_SYMBOLS = tuple(f"{s}-{k}-{'paid' if p else 'unpaid'}" for s in SIGNALS for k in KINDS for p in (True, False))


def soup_symbol(signal: int, kind: int, paid: bool) -> int:
    """The index in :data:`SOUP_SYMBOLS` of a served soup (``signal`` -1: none seen)."""
    s = 2 if signal < 0 else signal
    return (s * len(KINDS) + max(kind, 0)) * 2 + (0 if paid else 1)


@dataclass
class TeamGames:
    """Games of one split's partners with a teammate: per game its partner, label and soups; the
    partner's steps (features, action, game) for behaviour cloning; the team's IRL features for IRL."""

    layout: str
    partners: list[str]  # style name per game
    labels: np.ndarray  # class per game (only to score recognition)
    soups: list[list[int]]  # per game, the served soups' symbols
    obs: np.ndarray = field(repr=False)  # (steps, 96 + kinds) the partner's features
    actions: np.ndarray = field(repr=False)  # (steps,) its actions
    game: np.ndarray = field(repr=False)  # (steps,) the game index of each step
    features: np.ndarray | None = field(default=None, repr=False)  # (games, horizon, 6) both chefs' IRL features

    def sequences(self) -> dict[str, np.ndarray]:
        """Per game (``"<i>:<partner>"``), its soup symbols: the recogniser's team sequences."""
        return {f"{i}:{p}": np.asarray(s, np.int64) for i, (p, s) in enumerate(zip(self.partners, self.soups, strict=True))}


def team_games(layout: str, split: str = "train", games_per_partner: int = 10, seed: int = 0,
               teammate: Agent | None = None, horizon: int = 400) -> TeamGames:
    """Every partner of ``split`` for ``games_per_partner`` games of ``horizon`` steps with ``teammate``."""
    lay = load_layout(layout)
    k = kitchen(layout)
    styles = styles_of(split)
    partner = SignalPartner(styles, seed=seed + 1, games_per_member=games_per_partner, name=f"signal:{split}")
    cook = teammate if teammate is not None else SignalCook("coin", seed=seed)
    n = games_per_partner * len(styles)
    eng = OrderedEngine(lay, seer=lay.order_seer, kinds=lay.order_kinds)
    state = eng.reset(n, seed=seed)
    cook.reset(lay, COOK, n)
    partner.reset(lay, SEER, n)
    tracker = SoupTracker(k)
    tracker.reset(n)
    soups: list[list[int]] = [[] for _ in range(n)]
    obs_log, act_log, feat_log = [], [], []
    joint = np.zeros((n, 2), np.int64)
    for _ in range(horizon):
        plain = featurize(lay, state)
        seen = with_order_features(plain, eng.orders, lay.order_seer, eng.n_kinds)
        joint[:, COOK] = cook.act(state, plain)
        joint[:, SEER] = partner.act(state, seen)
        obs_log.append(seen[:, SEER].copy())
        act_log.append(joint[:, SEER].copy())
        orders = eng.orders.copy()  # the order each step was played for (a serve draws the next)
        res = eng.step(state, joint, check=False)
        by_order = ingredients_by_order(res.events, orders, eng.kinds)
        feat_log.append(event_features(by_order.code, by_order.flags).sum(axis=1))
        for g, s, kind, paid in tracker.update(state, res):
            soups[g].append(soup_symbol(s, kind, paid))
        cook.observe(joint, res)
        partner.observe(joint, res)
    members = partner.game_members
    return TeamGames(layout, [styles[j].name for j in members], np.asarray([styles[j].label for j in members]),
                     soups, np.concatenate(obs_log), np.concatenate(act_log),
                     np.tile(np.arange(n), horizon), np.stack(feat_log, axis=1))


__all__ = ["TeamGames", "team_games", "SOUP_SYMBOLS", "soup_symbol", "SIGNALS", "KINDS"]
