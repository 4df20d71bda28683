"""The paper's 6 IRL reward features, read from engine events, and segment feature counts.

Features per chef per step (0/1 each): onion into an empty pot, onion into a partly filled pot,
dish picked up (dispenser or counter), soup picked up from a pot, both (all) pots full after the
chef's action, soup served. A team's step features are the sum over both chefs; a segment's are
the sum over its steps.
"""

from __future__ import annotations

import numpy as np

from mesh.data import load_trials
from mesh.data.replay import replay_trial
from mesh.env import events as ev

FEATURE_NAMES = ("onion_in_empty_pot", "onion_in_partial_pot", "dish_pickup", "soup_pickup_pot",
                 "all_pots_full", "soup_served")
N_IRL_FEATURES = len(FEATURE_NAMES)


def event_features(code: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """(..., 6) float32 features of event arrays ``code`` and ``flags`` of any shape (...)."""
    code = np.asarray(code)
    flags = np.asarray(flags)
    pot = code == ev.EV_POT_ONION
    empty = (flags & ev.F_POT_WAS_EMPTY) != 0
    out = np.stack([
        pot & empty,
        pot & ~empty,
        (code == ev.EV_PICKUP_DISH_DISPENSER) | (code == ev.EV_PICKUP_DISH_COUNTER),
        code == ev.EV_PICKUP_SOUP_POT,
        (flags & ev.F_ALL_POTS_FULL) != 0,
        code == ev.EV_SERVE_SOUP,
    ], axis=-1)
    return out.astype(np.float32)


def segment_features(team_steps: np.ndarray, length: int) -> np.ndarray:
    """(S, 6) sums over consecutive non-overlapping segments of ``length`` steps of (T, 6) team features.

    A trailing part shorter than ``length`` is dropped.
    """
    T = team_steps.shape[0] // length * length
    return team_steps[:T].reshape(-1, length, team_steps.shape[-1]).sum(axis=1)


def trial_team_features(trial) -> np.ndarray:
    """(T, 6) team features of a human trial, from replaying it on the engine."""
    e = replay_trial(trial).result.events
    return event_features(e.code, e.flags).sum(axis=1)


def rollout_team_features(codes: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """(G, H, 6) team features of a harness rollout's (H, G, 2) event arrays."""
    return event_features(codes, flags).sum(axis=2).transpose(1, 0, 2)


def onion_role_assignments(layout: str, protocol: str = "train") -> dict[str, int]:
    """A stand-in strategy assignment (tests, development): 0 if chef 0 put more onions into pots, else 1."""
    trials = load_trials(split=None if protocol == "all" else "train", layouts=[layout])
    out = {}
    for tr in trials:
        code = replay_trial(tr).result.events.code
        n = (code == ev.EV_POT_ONION).sum(axis=0)
        out[tr.trial_id] = int(n[1] > n[0])
    return out
