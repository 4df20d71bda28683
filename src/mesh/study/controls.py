"""A participant's keyboard in a round: queued presses, the held move, and the key and focus logs."""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Callable

from mesh.env.state import STAY

MAX_QUEUED_ACTIONS = 2  # distinct presses waiting for a step (the newest kept)
MAX_KEYS_PER_STEP = 8
MAX_FOCUS_EVENTS = 200
MOVES = frozenset((0, 1, 2, 3))


class Controls:
    """One browser's input: queued presses, the held movement key, the key and focus logs.

    A press is queued (two at most); a held movement key (the browser's key-down) repeats every
    step until its key-up (:meth:`release`); browser auto-repeat events are not sent, so a release
    never leaves queued moves behind. ``player`` (a pair round's chef) is added to each key record;
    ``None`` for the one participant of a human-agent round.
    """

    def __init__(self, player: int | None = None, now: Callable[[], float] = time.time):
        self.player = player
        self.now = now  # the participant's clock (seconds)
        self.queue: deque[int] = deque(maxlen=MAX_QUEUED_ACTIONS)
        self.held: int | None = None
        self.keys: list[list] = []
        self.key_presses = 0
        self.focus_events: list[list] = []
        self.focus_losses = 0

    def _log(self, key: str, action: int, client_ts: float) -> None:
        if len(self.keys) < 4 * MAX_KEYS_PER_STEP:
            row = [key, action, client_ts, self.now() * 1000.0]
            self.keys.append(row if self.player is None else [*row, self.player])

    def key(self, action: int, key: str, client_ts: float, hold: bool = False) -> None:
        """A key press: queued for the next step(s) and logged with both clocks."""
        self.key_presses += 1
        self._log(key, action, client_ts)
        self.queue.append(action)
        if hold and action in MOVES:
            self.held = action

    def release(self, action: int, key: str, client_ts: float) -> None:
        """Key-up: the held movement stops at once (a tap that has not been applied yet still is)."""
        self._log("up:" + key, action, client_ts)
        if self.held == action:
            self.held = None

    def focus(self, event: str, t: int) -> None:
        """A focus/visibility change at step ``t`` (``blur``, ``focus``, ``hidden``, ``visible``)."""
        if event in ("blur", "hidden"):
            self.focus_losses += 1
            self.held = None
        if len(self.focus_events) < MAX_FOCUS_EVENTS:
            self.focus_events.append([t, event, round(self.now() * 1000.0, 1)])

    def next_action(self) -> int:
        """This step's action: the next queued press, else the held move, else stay."""
        return self.queue.popleft() if self.queue else (STAY if self.held is None else self.held)

    def take_keys(self) -> list[list]:
        keys, self.keys = self.keys, []
        return keys

    def focus_record(self) -> dict:
        return {"focus_losses": self.focus_losses, "focus_events": json.dumps(self.focus_events)}
