"""One played round as the scheduler ticks it and the database stores it, for both kinds of round.

:class:`RoundRecord` is what human-agent games (:class:`mesh.study.game.Game`) and human-human
games (:class:`mesh.study.pairs.PairGame`) share: the engine and state, the schedule fields the
:class:`mesh.study.game.Scheduler` uses, and the per-step recording (a step row like a 2019 trial
step: state before, joint action, events, reward, key log, beliefs, server time and lateness; the
actions, events and poses fluency is computed from; score and soups). A subclass only says where
the actions come from (:meth:`RoundRecord.joint_action`) and who is told.

A clock (:mod:`mesh.study.clock`) gives every time written: the wall clock in a real study, the
participants' simulated time in lockstep simulations.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable

import numpy as np

from mesh.env.engine import Engine
from mesh.env.events import EV_SERVE_SOUP
from mesh.env.layout import Layout
from mesh.env.orders import OrderedEngine
from mesh.rollouts.fluency import fluency_metrics, pose_changed
from mesh.study.clock import WALL_CLOCK, Clock
from mesh.study.protocol import encode_state_json


class RoundRecord:
    """The engine, the schedule and the recorded steps of one round; subclasses supply the actions.

    ``participant_ids`` are the humans playing (one, or chef 0 and chef 1); ``round_id`` is the
    round whose steps are recorded (chef 0's for a pair). ``lockstep``: the round advances when
    every human has sent their step (:meth:`Scheduler.step_request`), never on a timer.
    """

    kind = "round"

    def __init__(self, *, round_id: int, participant_ids: list[int], engine: Engine, n_steps: int,
                 step_s: float, clock: Clock = WALL_CLOCK, lockstep: bool = False,
                 orders: OrderedEngine | None = None, order_seed: int = 0):
        self.round_id = round_id
        self.participant_ids = list(participant_ids)
        self.engine = engine
        self.layout: Layout = engine.layout
        self.orders = orders  # None: a round without orders (the engine alone)
        self.order_seed = order_seed
        self.state = engine.reset(1) if orders is None else orders.reset(1, seed=order_seed)
        self.n_steps = n_steps
        self.step_s = step_s
        self.clock = clock
        self.lockstep = lockstep
        self.ready: set[int] = set()  # lockstep: the players whose step for ``t`` arrived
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

    # -- what a subclass says -----------------------------------------------------------------
    def joint_action(self) -> tuple[np.ndarray, list]:
        """This step's (1, 2) joint action and the key log rows since the last step."""
        raise NotImplementedError

    def observe(self, joint: np.ndarray, res) -> list | None:  # noqa: ANN001
        """After the engine step: the agent's beliefs to store (None: no agent)."""
        return None

    def done(self) -> bool:
        """Whether the round ends after this step."""
        return self.t >= self.n_steps

    def send(self, msg: str) -> None:
        raise NotImplementedError

    def send_frame(self) -> None:
        """The new frame to every browser, each as :meth:`message` writes it for its chef."""
        raise NotImplementedError

    # -- shared --------------------------------------------------------------------------------
    @property
    def humans(self) -> int:
        """How many participants send steps (lockstep waits for all of them)."""
        return len(self.participant_ids)

    def now(self) -> float:
        """The time of chef 0's participant (the one whose round records the steps)."""
        return self.clock.now(self.participant_ids[0])

    def seen_order(self, chef: int | None) -> str | None:
        """The current order if ``chef`` may see it (the seer), else None (also in rounds without orders)."""
        return None if self.orders is None or chef is None else self.orders.seen_order(0, chef)

    def message(self, kind: str = "s", chef: int | None = None) -> str:
        """The frame for the browser of ``chef``: the current order is in it only if that chef is the seer."""
        left = max(0.0, (self.n_steps - self.t) * self.step_s)
        order = self.seen_order(chef)
        extra = f',"order":"{order}"' if order else ""
        return (f'{{"type":"{kind}","t":{self.t},"left":{left:.2f},'
                f'"soups":{self.soups}{extra},"state":{self.state_json}}}')

    def order_settings(self) -> dict | None:
        """What the round's orders were (stored with the round): seer chef, kinds, value and seed."""
        o = self.orders
        if o is None:
            return None
        return {"seer": int(o.seer[0]), "kinds": list(o.kinds), "value": o.value, "seed": self.order_seed}

    def tick(self, lateness_ms: float) -> None:
        """Advance one step: the actions, the engine, the record; the new frame to the browser(s)."""
        joint, keys = self.joint_action()
        before = self.state_json
        order = None if self.orders is None else self.orders.order_kind(0)
        res = (self.orders or self.engine).step(self.state, joint, check=False)
        beliefs = self.observe(joint, res)
        for pk in self.participant_ids:
            self.clock.advance(pk, self.step_s)
        e0, e1 = int(res.events.code[0, 0]), int(res.events.code[0, 1])
        reward = float(res.reward[0])
        a0, a1 = int(joint[0, 0]), int(joint[0, 1])
        self.rows.append({
            "round_id": self.round_id, "t": self.t, "state": before, "a0": a0, "a1": a1, "e0": e0, "e1": e1,
            "reward": reward, "keys": json.dumps(keys) if keys else "[]",
            "beliefs": None if beliefs is None else json.dumps(np.round(np.asarray(beliefs)[0], 5).tolist()),
            "server_ts": self.now(), "lateness_ms": round(lateness_ms, 3), "order_kind": order})
        self.actions.append((a0, a1))
        self.events.append((e0, e1))
        self.pos.append((int(self.state.pos[0, 0]), int(self.state.pos[0, 1])))
        self.ori.append((int(self.state.ori[0, 0]), int(self.state.ori[0, 1])))
        self.score += reward
        self.soups += (e0 == EV_SERVE_SOUP) + (e1 == EV_SERVE_SOUP)
        self.t += 1
        self.ready.clear()
        self.state_json = encode_state_json(self.state)
        if self.done():
            self.finished = True
        self.send_frame()

    def take_rows(self) -> list[dict]:
        rows, self.rows = self.rows, []
        return rows

    def fluency(self, human_index: int) -> dict:
        """The fluency measures with chef ``human_index`` as the human (docs/fluency.md)."""
        acts = np.asarray(self.actions, np.int64).reshape(-1, 2)
        evs = np.asarray(self.events, np.int64).reshape(-1, 2)
        moved = pose_changed(np.asarray(self.pos), np.asarray(self.ori))
        return fluency_metrics(acts, evs, human_index, self.step_s, moved=moved)

    def summaries(self) -> list[tuple[int, dict]]:
        """(round id, :meth:`played` so far) of each human's round: written with every flush of the
        steps, so that an attempt a crash interrupts keeps its summary (see Store.recover)."""
        raise NotImplementedError

    def played(self, controls) -> dict:  # noqa: ANN001 - a mesh.study.controls.Controls
        """The columns every stored round gets, finished or aborted, for one participant's keyboard."""
        out = {"n_steps": self.t, "soups": int(self.soups), "key_presses": controls.key_presses,
               "final_state": self.state_json, **controls.focus_record()}
        if self.orders is not None:
            out["orders"] = json.dumps(self.order_settings())
        return out


SendFn = Callable[[str], None]
