"""The times a study server writes: the wall clock, or simulated time for lockstep simulations.

Every timestamp of the database (sessions, answers, rounds, steps, key logs) is read from a
:class:`Clock`. A real study uses :data:`WALL_CLOCK`. A lockstep simulation (``lockstep = true``,
what ``mesh study simulate`` runs) uses a :class:`VirtualClock`: each participant's time starts at
the epoch and moves on by one step's length for every step their rounds play, so the stored times
depend on the seed and the game, never on how fast the machine ran the simulation.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    def now(self, pk: int | None = None) -> float:
        """Seconds since 1970 for participant ``pk`` (None: the server)."""

    def advance(self, pk: int, seconds: float) -> None:
        """Participant ``pk`` played ``seconds`` of a round."""


class WallClock:
    """``time.time()`` for everyone."""

    def now(self, pk: int | None = None) -> float:
        return time.time()

    def advance(self, pk: int, seconds: float) -> None:
        pass


class VirtualClock:
    """Each participant's simulated time: ``epoch`` plus the seconds of the steps they played.

    Read from the database thread and advanced by the game loop, hence the lock.
    """

    def __init__(self, epoch: float = 0.0):
        self.epoch = epoch
        self._played: dict[int, float] = {}
        self._lock = threading.Lock()

    def now(self, pk: int | None = None) -> float:
        with self._lock:
            # to the microsecond: the sum of many step lengths carries float noise
            return round(self.epoch + (self._played.get(pk, 0.0) if pk is not None else 0.0), 6)

    def advance(self, pk: int, seconds: float) -> None:
        with self._lock:
            self._played[pk] = self._played.get(pk, 0.0) + seconds


WALL_CLOCK = WallClock()
