"""Objective collaborative fluency (Hoffman 2019) on Overcooked game logs.

The operational definition (docs/fluency.md) is shared by the simulation harness and the study:

* a chef is **active** at step t if its action is a move (up/down/right/left) that changed its pose
  (cell or facing; when poses are unknown every move counts), or an interact whose event is neither
  ``EV_NONE`` nor ``EV_NOOP``; otherwise it is **idle** (stay, a bump that changed nothing, an
  interact that did nothing);
* human/robot idle time = idle steps x ``step_s``; concurrent activity = steps where both are
  active x ``step_s``;
* functional delay: a *handover* happens when chef Y starts an activity burst at step s while the
  other chef X is idle at s, X's latest burst ended at step e < s, and Y's own previous burst ended
  no later than e. Its delay is (s - e - 1) x ``step_s`` (steps in which neither works). The
  functional delay is the mean over all handovers in both directions, 0.0 when there is none.
"""

from __future__ import annotations

import numpy as np

from mesh.env.events import EV_NONE, EV_NOOP

MOVES = (0, 1, 2, 3)
INTERACT = 5


def active_mask(actions: np.ndarray, event_codes: np.ndarray, moved: np.ndarray | None = None) -> np.ndarray:
    """(T, 2) bool: which chef is active at which step (see the module docstring)."""
    a = np.asarray(actions)
    ev = np.asarray(event_codes)
    is_move = a <= 3
    if moved is not None:
        is_move &= np.asarray(moved, dtype=bool)
    did = (a == INTERACT) & (ev != EV_NONE) & (ev != EV_NOOP)
    return is_move | did


def pose_changed(pos: np.ndarray, ori: np.ndarray) -> np.ndarray:
    """(T, 2) bool from (T+1, 2) positions and orientations: did step t change the chef's pose."""
    pos, ori = np.asarray(pos), np.asarray(ori)
    return (pos[1:] != pos[:-1]) | (ori[1:] != ori[:-1])


def _bursts(active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (inclusive) steps of the maximal runs of True."""
    x = np.concatenate([[0], active.astype(np.int8), [0]])
    d = np.diff(x)
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1


def functional_delays(active: np.ndarray) -> list[int]:
    """Delays in steps of every handover (see the module docstring), both directions."""
    delays: list[int] = []
    bursts = [_bursts(active[:, i]) for i in range(2)]
    for y in range(2):
        x = 1 - y
        starts_y, ends_y = bursts[y]
        ends_x = bursts[x][1]
        for k, s in enumerate(starts_y):
            if active[s, x]:
                continue
            i = np.searchsorted(ends_x, s) - 1  # X's latest burst end before s
            if i < 0:
                continue
            e = int(ends_x[i])
            prev_end_y = int(ends_y[k - 1]) if k > 0 else -1
            if prev_end_y <= e:
                delays.append(int(s) - e - 1)
    return delays


def fluency_metrics(actions, event_codes, human_index: int, step_s: float = 0.15,
                    moved=None) -> dict[str, float]:
    """Human idle, robot idle, concurrent activity and functional delay, all in seconds.

    ``actions`` and ``event_codes`` have shape (T, 2); ``moved`` (T, 2) bool optionally says whether
    each move changed the chef's pose (see :func:`pose_changed`).
    """
    a = np.asarray(actions)
    if a.ndim != 2 or a.shape[1] != 2 or np.asarray(event_codes).shape != a.shape:
        raise ValueError("actions and event_codes must both have shape (T, 2).")
    if human_index not in (0, 1):
        raise ValueError("human_index must be 0 or 1.")
    act = active_mask(a, event_codes, moved)
    h, r = act[:, human_index], act[:, 1 - human_index]
    delays = functional_delays(act)
    return {
        "human_idle_s": float((~h).sum() * step_s),
        "robot_idle_s": float((~r).sum() * step_s),
        "concurrent_s": float((h & r).sum() * step_s),
        "functional_delay_s": float(np.mean(delays) * step_s) if delays else 0.0,
    }
