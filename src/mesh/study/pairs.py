"""Human-human rounds: two participants' browsers drive the two chefs of one game.

A :class:`PairGame` is ticked by the same :class:`mesh.study.game.Scheduler` as the human-agent
games: one tick pops each player's next queued action (stay if none, the held move while a key is
held), steps the engine once and sends the same frame to both browsers. Each step is recorded like
a 2019 trial step (the shared :class:`mesh.study.record.RoundRecord`) under the round of the
participant playing chef 0; both participants' rounds get their own summary (fluency from their
own side).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mesh.env.orders import OrderedEngine
from mesh.study.clock import WALL_CLOCK, Clock
from mesh.study.controls import Controls
from mesh.study.game import engine_for
from mesh.study.record import RoundRecord

HUMAN = "human"  # the ``agent`` of a human-human round


class PairGame(RoundRecord):
    """One round played by two participants (chef 0 and chef 1)."""

    kind = "pair"

    def __init__(self, *, round_ids: list[int], participant_ids: list[int], stage_indexes: list[int],
                 layout: str, n_steps: int, step_s: float, rules: str, sends: list[Callable[[str], None]],
                 clock: Clock = WALL_CLOCK, lockstep: bool = False, orders: OrderedEngine | None = None,
                 order_seed: int = 0):
        super().__init__(round_id=round_ids[0], participant_ids=participant_ids, engine=engine_for(layout, rules),
                         n_steps=n_steps, step_s=step_s, clock=clock, lockstep=lockstep, orders=orders,
                         order_seed=order_seed)
        self.round_ids = list(round_ids)  # the scheduler's key is chef 0's, whose round records the steps
        self.stage_indexes = list(stage_indexes)
        self.sends = list(sends)
        self.controls = [Controls(chef, now=lambda pk=pk: clock.now(pk)) for chef, pk in enumerate(participant_ids)]
        self.sides = [PairSide(self, 0), PairSide(self, 1)]

    def send(self, msg: str) -> None:
        """To both browsers."""
        for s in self.sends:
            s(msg)

    def send_frame(self) -> None:
        """Each browser its own frame: the order only in the seer's."""
        for chef, s in enumerate(self.sends):
            s(self.message(chef=chef))

    def joint_action(self) -> tuple[np.ndarray, list]:
        joint = np.array([[self.controls[0].next_action(), self.controls[1].next_action()]], np.int64)
        return joint, self.controls[0].take_keys() + self.controls[1].take_keys()

    def result_for(self, player: int, min_key_presses: int) -> dict:
        """Player ``player``'s round summary (fluency with them as the human, the partner as the other)."""
        c = self.controls[player]
        return {**self.played(c), "flagged": c.key_presses < min_key_presses, **self.fluency(player)}

    def summaries(self) -> list[tuple[int, dict]]:
        return [(rid, self.played(c)) for rid, c in zip(self.round_ids, self.controls, strict=True)]

    def store_abort(self, store) -> None:  # noqa: ANN001
        """Both rounds kept as aborted attempts, with every step played (see Scheduler.cancel)."""
        store.submit(store.abort_pair, self.round_ids, self.take_rows(), [self.played(c) for c in self.controls])


class PairSide:
    """What one participant's connection holds: their chef of a :class:`PairGame`.

    It answers the server's ``key``/``release``/``focus``/``step`` calls for that chef only.
    """

    def __init__(self, game: PairGame, player: int):
        self.game = game
        self.player = player

    @property
    def finished(self) -> bool:
        return self.game.finished

    @property
    def cancelled(self) -> bool:
        return self.game.cancelled

    @property
    def other(self) -> PairSide:
        return self.game.sides[1 - self.player]

    def key(self, action: int, key: str, client_ts: float, hold: bool = False) -> None:
        self.game.controls[self.player].key(action, key, client_ts, hold)

    def release(self, action: int, key: str, client_ts: float) -> None:
        self.game.controls[self.player].release(action, key, client_ts)

    def focus(self, event: str) -> None:
        self.game.controls[self.player].focus(event, self.game.t)

    def send(self, msg: str) -> None:
        self.game.sends[self.player](msg)
