"""Human-human rounds: two participants' browsers drive the two chefs of one game.

A :class:`PairGame` is ticked by the same :class:`mesh.study.game.Scheduler` as the human-agent
games: one tick pops each player's next queued action (stay if none, the held move while a key is
held), steps the engine once and sends the same frame to both browsers. Each step is recorded like
a 2019 trial step (state before, joint action, events, reward, server time) under the round of the
participant playing chef 0; both participants' rounds get their own summary (fluency from their
own side).
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable

import numpy as np

from mesh.env.events import EV_SERVE_SOUP
from mesh.env.layout import Layout
from mesh.rollouts.fluency import fluency_metrics, pose_changed
from mesh.study.game import Controls, engine_for
from mesh.study.protocol import encode_state_json

HUMAN = "human"  # the ``agent`` of a human-human round


class PairGame:
    """One round played by two participants (chef 0 and chef 1)."""

    kind = "pair"

    def __init__(self, *, round_ids: list[int], participant_ids: list[int], stage_indexes: list[int],
                 layout: str, n_steps: int, step_s: float, rules: str, sends: list[Callable[[str], None]]):
        self.round_ids = list(round_ids)
        self.round_id = self.round_ids[0]  # the scheduler's key; its round records the steps
        self.participant_ids = list(participant_ids)
        self.stage_indexes = list(stage_indexes)
        self.engine = engine_for(layout, rules)
        self.layout: Layout = self.engine.layout
        self.state = self.engine.reset(1)
        self.n_steps = n_steps
        self.step_s = step_s
        self.sends = list(sends)
        self.controls = [Controls(0), Controls(1)]
        self.sides = [PairSide(self, 0), PairSide(self, 1)]
        self.rows: list[dict] = []
        self.actions: list[tuple[int, int]] = []
        self.events: list[tuple[int, int]] = []
        self.pos: list[tuple[int, int]] = [tuple(int(v) for v in self.state.pos[0])]
        self.ori: list[tuple[int, int]] = [tuple(int(v) for v in self.state.ori[0])]
        self.score = 0.0
        self.soups = 0
        self.t = 0
        self.due = 0.0
        self.handle: asyncio.TimerHandle | None = None
        self.finished = False
        self.cancelled = False
        self.state_json = encode_state_json(self.state)

    def send(self, msg: str) -> None:
        """To both browsers."""
        for s in self.sends:
            s(msg)

    def message(self, kind: str = "s") -> str:
        left = max(0.0, (self.n_steps - self.t) * self.step_s)
        return (f'{{"type":"{kind}","t":{self.t},"left":{left:.2f},'
                f'"soups":{self.soups},"state":{self.state_json}}}')

    def tick(self, lateness_ms: float) -> None:
        """Advance one step with both players' actions."""
        joint = np.array([[self.controls[0].next_action(), self.controls[1].next_action()]], np.int64)
        before = self.state_json
        res = self.engine.step(self.state, joint, check=False)
        e0, e1 = int(res.events.code[0, 0]), int(res.events.code[0, 1])
        reward = float(res.reward[0])
        a0, a1 = int(joint[0, 0]), int(joint[0, 1])
        keys = self.controls[0].take_keys() + self.controls[1].take_keys()
        self.rows.append({
            "round_id": self.round_id, "t": self.t, "state": before, "a0": a0, "a1": a1, "e0": e0, "e1": e1,
            "reward": reward, "keys": json.dumps(keys) if keys else "[]", "beliefs": None,
            "server_ts": time.time(), "lateness_ms": round(lateness_ms, 3)})
        self.actions.append((a0, a1))
        self.events.append((e0, e1))
        self.pos.append((int(self.state.pos[0, 0]), int(self.state.pos[0, 1])))
        self.ori.append((int(self.state.ori[0, 0]), int(self.state.ori[0, 1])))
        self.score += reward
        self.soups += (e0 == EV_SERVE_SOUP) + (e1 == EV_SERVE_SOUP)
        self.t += 1
        self.state_json = encode_state_json(self.state)
        if self.t >= self.n_steps:
            self.finished = True
        self.send(self.message())

    def take_rows(self) -> list[dict]:
        rows, self.rows = self.rows, []
        return rows

    def result_for(self, player: int, min_key_presses: int) -> dict:
        """Player ``player``'s round summary (fluency with them as the human, the partner as the other)."""
        acts = np.asarray(self.actions, np.int64).reshape(-1, 2)
        evs = np.asarray(self.events, np.int64).reshape(-1, 2)
        moved = pose_changed(np.asarray(self.pos), np.asarray(self.ori))
        flu = fluency_metrics(acts, evs, player, self.step_s, moved=moved)
        c = self.controls[player]
        return {"n_steps": self.t, "soups": int(self.soups), "key_presses": c.key_presses,
                "flagged": c.key_presses < min_key_presses, "final_state": self.state_json,
                **c.focus_record(), **flu}

    def store_abort(self, store) -> None:  # noqa: ANN001
        """Both rounds kept as aborted attempts, with every step played (see Scheduler.cancel)."""
        extras = [{"n_steps": self.t, "soups": int(self.soups), "key_presses": c.key_presses,
                   "final_state": self.state_json, **c.focus_record()} for c in self.controls]
        store.submit(store.abort_pair, self.round_ids, self.take_rows(), extras)


class PairSide:
    """What one participant's connection holds: their chef of a :class:`PairGame`.

    It answers the server's ``key``/``release``/``focus`` calls for that chef only.
    """

    def __init__(self, game: PairGame, player: int):
        self.game = game
        self.player = player

    @property
    def finished(self) -> bool:
        return self.game.finished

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
