"""Subtask annotation: the paper's 7 high-level subtasks per player per step, read from engine events.

Subtasks: pickup_onion (dispenser or counter), place_onion (counter or pot), pickup_dish
(dispenser or counter), place_dish (counter), pickup_soup (from a pot with a dish, or from a
counter), place_soup (counter), serve_soup (serving window). The 2019 layouts have onions only; the
kitchens with tomatoes (the hidden-order testbed) add the ingredient kind, :data:`TOMATO_SUBTASKS`:
tomato events map to pickup_tomato / place_tomato, and a soup of tomatoes only is picked up, placed
and served as pickup_tomato_soup / place_tomato_soup / serve_tomato_soup (any soup with an onion
keeps the 2019 names, so the 2019 trials are annotated as before). The team sequence ξ orders both
players' subtasks in time, player 0 before player 1 within a step.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from mesh.data.replay import replay_trial
from mesh.data.trials import load_trials
from mesh.env import events as ev
from mesh.errors import MeshError

SUBTASKS = ("pickup_onion", "place_onion", "pickup_dish", "place_dish", "pickup_soup", "place_soup", "serve_soup")
TOMATO_SUBTASKS = ("pickup_tomato", "place_tomato", "pickup_tomato_soup", "place_tomato_soup", "serve_tomato_soup")
# soup events whose subtask takes the soup's kind: the soup is held after (pickups) or before the step
_SOUP_AFTER = (ev.EV_PICKUP_SOUP_POT, ev.EV_PICKUP_SOUP_COUNTER)
_SOUP_BEFORE = (ev.EV_PLACE_SOUP_COUNTER, ev.EV_SERVE_SOUP)

EVENT_TO_SUBTASK = {
    ev.EV_PICKUP_ONION_DISPENSER: ("pickup_onion", "dispenser"),
    ev.EV_PICKUP_ONION_COUNTER: ("pickup_onion", "counter"),
    ev.EV_PLACE_ONION_COUNTER: ("place_onion", "counter"),
    ev.EV_POT_ONION: ("place_onion", "pot"),
    ev.EV_PICKUP_DISH_DISPENSER: ("pickup_dish", "dispenser"),
    ev.EV_PICKUP_DISH_COUNTER: ("pickup_dish", "counter"),
    ev.EV_PLACE_DISH_COUNTER: ("place_dish", "counter"),
    ev.EV_PICKUP_SOUP_POT: ("pickup_soup", "pot"),
    ev.EV_PICKUP_SOUP_COUNTER: ("pickup_soup", "counter"),
    ev.EV_PLACE_SOUP_COUNTER: ("place_soup", "counter"),
    ev.EV_SERVE_SOUP: ("serve_soup", "serving"),
    ev.EV_PICKUP_TOMATO_DISPENSER: ("pickup_tomato", "dispenser"),
    ev.EV_PICKUP_TOMATO_COUNTER: ("pickup_tomato", "counter"),
    ev.EV_PLACE_TOMATO_COUNTER: ("place_tomato", "counter"),
    ev.EV_POT_TOMATO: ("place_tomato", "pot"),
}

COLUMNS = ["layout", "team", "split", "t", "time_s", "player", "subtask", "where", "x", "y", "score"]


def annotate(codes: np.ndarray, cells: np.ndarray, width: int,
             tomato_soup: np.ndarray | None = None) -> list[tuple[int, int, str, str, int, int]]:
    """(t, player, subtask, where, x, y) for every subtask in (T, 2) event codes and cells, in ξ order;
    ``tomato_soup`` (T, 2) bool: the soup of that event is a tomato soup (:func:`tomato_soups`)."""
    rows = []
    ts, ps = np.nonzero(np.isin(codes, list(EVENT_TO_SUBTASK)))
    for t, p in zip(ts.tolist(), ps.tolist(), strict=True):  # np.nonzero is row-major: t, then player
        name, where = EVENT_TO_SUBTASK[int(codes[t, p])]
        if tomato_soup is not None and tomato_soup[t, p] and name.endswith("_soup"):
            name = name.replace("_soup", "_tomato_soup")
        c = int(cells[t, p])
        rows.append((t, p, name, where, c % width, c // width))
    return rows


def tomato_soups(codes: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(T, 2) bool: the soup a soup event (pickup, place, serve) moves is tomatoes only, from
    ``held_soup`` (T, 2, 3) before and after each step."""
    held = np.where(np.isin(codes, _SOUP_AFTER)[..., None], after, before)
    return np.isin(codes, _SOUP_AFTER + _SOUP_BEFORE) & (held[..., 0] == 0) & (held[..., 1] > 0)


def trial_subtasks(trial) -> pd.DataFrame:
    """The team sequence ξ of one trial as a table (columns :data:`COLUMNS`)."""
    rep = replay_trial(trial)
    codes = rep.result.events.code
    soups = tomato_soups(codes, trial.states.held_soup[:-1], trial.states.held_soup[1:])
    rows = annotate(codes, rep.result.events.cell, len(trial.grid[0]), soups)
    df = pd.DataFrame(rows, columns=["t", "player", "subtask", "where", "x", "y"])
    df.insert(0, "split", trial.split)
    df.insert(0, "team", trial.trial_id)
    df.insert(0, "layout", trial.layout)
    df.insert(4, "time_s", trial.time_elapsed[df["t"].to_numpy()] if len(df) else np.zeros(0, np.float32))
    df["score"] = trial.score
    return df[COLUMNS]


def subtask_table(trials) -> pd.DataFrame:
    """ξ of many trials, concatenated, ordered by (team, t, player)."""
    frames = [trial_subtasks(tr) for tr in trials]
    if not frames:
        return pd.DataFrame(columns=COLUMNS)
    return pd.concat(frames, ignore_index=True)


def load_subtask_table(protocol: str = "all", layouts: list[str] | None = None) -> pd.DataFrame:
    """ξ of the 2019 trials: protocol ``all`` (both splits, as in the paper) or ``train`` (train split)."""
    if protocol not in ("all", "train", "test"):
        raise MeshError(f"unknown protocol '{protocol}'; use all or train.")
    split = None if protocol == "all" else protocol
    return subtask_table(load_trials(split=split, layouts=layouts))


def subtask_counts(df: pd.DataFrame, names: tuple[str, ...] = SUBTASKS) -> dict[str, list[int]]:
    """{subtask: [player0_count, player1_count]} for the 7 subtasks (or ``names``)."""
    out = {}
    for name in names:
        sub = df[df["subtask"] == name]
        out[name] = [int((sub["player"] == 0).sum()), int((sub["player"] == 1).sum())]
    return out
