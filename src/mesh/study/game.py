"""The server-authoritative game loop: every game is ticked by the one asyncio loop at its schedule.

Each game's next step is a timer (``loop.call_at``) on the shared loop, not a task: a tick pops the
human's next queued action (stay if none), asks the agent, steps the engine, records the step and
queues the new state for the browser. Lateness (actual minus scheduled tick time) is recorded per
tick. Step rows are handed to the database thread in batches every ``flush_s`` seconds.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mesh.agents import make_agent
from mesh.env.engine import Engine
from mesh.env.events import EV_SERVE_SOUP
from mesh.env.features import featurize
from mesh.env.layout import Layout, load_layout
from mesh.env.state import STAY
from mesh.rollouts.fluency import fluency_metrics, pose_changed
from mesh.study.protocol import encode_state_json

MAX_QUEUED_ACTIONS = 2  # distinct presses waiting for a step (the newest kept)
MAX_KEYS_PER_STEP = 8
MAX_FOCUS_EVENTS = 200
MOVES = frozenset((0, 1, 2, 3))

_ENGINES: dict[tuple[str, str], Engine] = {}


def engine_for(layout: str, rules: str) -> Engine:
    key = (layout, rules)
    if key not in _ENGINES:
        _ENGINES[key] = Engine(load_layout(layout), rules=rules)
    return _ENGINES[key]


@dataclass
class Metrics:
    """Tick lateness of the whole server (ms), bounded."""

    lateness_ms: deque = field(default_factory=lambda: deque(maxlen=500_000))
    max_games: int = 0
    ticks: int = 0
    spikes: deque = field(default_factory=lambda: deque(maxlen=50))  # (loop time, lateness, live games)

    gc_max_ms: float = 0.0
    _gc_t0: float = 0.0

    def gc_callback(self, phase: str, info: dict) -> None:
        """``gc.callbacks`` hook: the longest collection pause."""
        if phase == "start":
            self._gc_t0 = time.perf_counter()
        else:
            self.gc_max_ms = max(self.gc_max_ms, (time.perf_counter() - self._gc_t0) * 1000.0)

    def summary(self) -> dict:
        arr = np.asarray(self.lateness_ms, dtype=np.float64)
        if arr.size == 0:
            return {"ticks": 0, "max_concurrent_games": self.max_games}
        return {"ticks": int(arr.size), "max_concurrent_games": self.max_games, "spikes": list(self.spikes),
                "gc_max_ms": round(self.gc_max_ms, 2),
                "p50_ms": float(np.percentile(arr, 50)), "p99_ms": float(np.percentile(arr, 99)),
                "max_ms": float(arr.max()), "mean_ms": float(arr.mean())}

    def reset(self) -> None:
        self.lateness_ms.clear()
        self.spikes.clear()
        self.gc_max_ms = 0.0
        self.max_games = 0
        self.ticks = 0


class Controls:
    """One browser's input: queued presses, the held movement key, the key and focus logs.

    A press is queued (two at most); a held movement key (the browser's key-down) repeats every
    step until its key-up (:meth:`release`); browser auto-repeat events are not sent, so a release
    never leaves queued moves behind. ``player`` (a pair round's chef) is added to each key record;
    ``None`` for the one participant of a human-agent round.
    """

    def __init__(self, player: int | None = None):
        self.player = player
        self.queue: deque[int] = deque(maxlen=MAX_QUEUED_ACTIONS)
        self.held: int | None = None
        self.keys: list[list] = []
        self.key_presses = 0
        self.focus_events: list[list] = []
        self.focus_losses = 0

    def _log(self, key: str, action: int, client_ts: float) -> None:
        if len(self.keys) < 4 * MAX_KEYS_PER_STEP:
            row = [key, action, client_ts, time.time() * 1000.0]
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
            self.focus_events.append([t, event, round(time.time() * 1000.0, 1)])

    def next_action(self) -> int:
        """This step's action: the next queued press, else the held move, else stay."""
        return self.queue.popleft() if self.queue else (STAY if self.held is None else self.held)

    def take_keys(self) -> list[list]:
        keys, self.keys = self.keys, []
        return keys

    def focus_record(self) -> dict:
        return {"focus_losses": self.focus_losses, "focus_events": json.dumps(self.focus_events)}


class Game:
    """One round (or the tutorial) between a participant and an agent."""

    def __init__(self, *, round_id: int, participant_id: int, stage_index: int, stage: dict, layout: str,
                 agent: str, agent_index: int, n_steps: int, step_s: float, rules: str, seed: int,
                 send: Callable[[str], None], agent_hash: str = ""):
        self.round_id = round_id
        self.participant_id = participant_id
        self.stage_index = stage_index
        self.stage = stage
        self.kind = stage["kind"]
        self.engine = engine_for(layout, rules)
        self.layout: Layout = self.engine.layout
        self.agent_name = agent
        self.agent_hash = agent_hash
        self.agent = make_agent(agent, self.layout, seed=seed)
        self.agent_index = agent_index
        self.human_index = 1 - agent_index
        self.agent.reset(self.layout, agent_index)
        self.state = self.engine.reset(1)
        self.n_steps = n_steps
        self.step_s = step_s
        self.send = send
        self.controls = Controls()  # the participant's keyboard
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

    @property
    def key_presses(self) -> int:
        return self.controls.key_presses

    def key(self, action: int, key: str, client_ts: float, hold: bool = False) -> None:
        """A key press of the participant (:meth:`Controls.key`)."""
        self.controls.key(action, key, client_ts, hold)

    def release(self, action: int, key: str, client_ts: float) -> None:
        """A key-up of the participant (:meth:`Controls.release`)."""
        self.controls.release(action, key, client_ts)

    def focus(self, event: str) -> None:
        """A focus/visibility change in the browser during the round (:meth:`Controls.focus`)."""
        self.controls.focus(event, self.t)

    def message(self, kind: str = "s") -> str:
        left = max(0.0, (self.n_steps - self.t) * self.step_s)
        return (f'{{"type":"{kind}","t":{self.t},"left":{left:.2f},'
                f'"soups":{self.soups},"state":{self.state_json}}}')

    def tick(self, lateness_ms: float) -> None:
        """Advance one step."""
        human = self.controls.next_action()
        obs = featurize(self.layout, self.state)
        agent = int(self.agent.act(self.state, obs)[0])
        joint = np.zeros((1, 2), np.int64)
        joint[0, self.human_index] = human
        joint[0, self.agent_index] = agent
        before = self.state_json
        res = self.engine.step(self.state, joint, check=False)
        e0, e1 = int(res.events.code[0, 0]), int(res.events.code[0, 1])
        reward = float(res.reward[0])
        self.agent.observe(joint, res)
        beliefs = self.agent.beliefs()
        a0, a1 = int(joint[0, 0]), int(joint[0, 1])
        self.rows.append({
            "round_id": self.round_id, "t": self.t, "state": before, "a0": a0, "a1": a1, "e0": e0, "e1": e1,
            "reward": reward, "keys": json.dumps(keys) if (keys := self.controls.take_keys()) else "[]",
            "beliefs": None if beliefs is None else json.dumps(np.round(np.asarray(beliefs)[0], 5).tolist()),
            "server_ts": time.time(), "lateness_ms": round(lateness_ms, 3)})
        self.actions.append((a0, a1))
        self.events.append((e0, e1))
        self.pos.append((int(self.state.pos[0, 0]), int(self.state.pos[0, 1])))
        self.ori.append((int(self.state.ori[0, 0]), int(self.state.ori[0, 1])))
        self.score += reward
        self.soups += (e0 == EV_SERVE_SOUP) + (e1 == EV_SERVE_SOUP)
        self.t += 1
        self.state_json = encode_state_json(self.state)
        if self.t >= self.n_steps or (self.kind == "tutorial" and self.soups >= 1):
            self.finished = True
        self.send(self.message())

    def take_rows(self) -> list[dict]:
        rows, self.rows = self.rows, []
        return rows

    def result(self, min_key_presses: int) -> dict:
        """The round's summary for the rounds table (fluency per docs/fluency.md)."""
        acts = np.asarray(self.actions, np.int64).reshape(-1, 2)
        evs = np.asarray(self.events, np.int64).reshape(-1, 2)
        moved = pose_changed(np.asarray(self.pos), np.asarray(self.ori))
        flu = fluency_metrics(acts, evs, self.human_index, self.step_s, moved=moved)
        flagged = self.kind == "round" and self.key_presses < min_key_presses
        return {"n_steps": self.t, "soups": int(self.soups), "key_presses": self.key_presses, "flagged": flagged,
                "final_state": self.state_json, **self.focus_record(), **flu}

    def focus_record(self) -> dict:
        return self.controls.focus_record()

    def store_abort(self, store) -> None:  # noqa: ANN001
        """Kept as an aborted attempt with every step played (see :meth:`Scheduler.cancel`)."""
        extra = {"n_steps": self.t, "soups": int(self.soups), "key_presses": self.key_presses,
                 "final_state": self.state_json, **self.focus_record()}
        store.submit(store.abort_round, self.round_id, self.take_rows(), extra)


class Scheduler:
    """Ticks all games on the running loop and batches their step rows to the database."""

    def __init__(self, store, flush_s: float = 1.0, on_finish: Callable[[Game], None] | None = None):
        self.store = store
        self.flush_s = flush_s
        self.games: dict[int, Game] = {}
        self.metrics = Metrics()
        self.on_finish = on_finish
        self._flush_handle: asyncio.TimerHandle | None = None
        self.loop: asyncio.AbstractEventLoop | None = None

    def start(self) -> None:
        self.loop = asyncio.get_running_loop()
        self._flush_handle = self.loop.call_later(self.flush_s, self._flush)

    def stop(self) -> None:
        if self._flush_handle:
            self._flush_handle.cancel()
        for g in list(self.games.values()):
            self.cancel(g)

    def add(self, game: Game, delay_s: float) -> None:
        assert self.loop is not None
        self.games[game.round_id] = game
        self.metrics.max_games = max(self.metrics.max_games, len(self.games))
        game.due = self.loop.time() + delay_s
        game.handle = self.loop.call_at(game.due, self._tick, game)

    def cancel(self, game: Game) -> None:
        """Stop a game that did not finish; it is stored as an aborted attempt with every step played."""
        if game.handle:
            game.handle.cancel()
        game.cancelled = True
        if self.games.pop(game.round_id, None) is not None and not game.finished:
            game.store_abort(self.store)

    def _tick(self, game: Game) -> None:
        assert self.loop is not None
        if game.cancelled:
            return
        now = self.loop.time()
        late = (now - game.due) * 1000.0
        self.metrics.lateness_ms.append(late)
        if late > 15.0:
            self.metrics.spikes.append((round(now, 3), round(late, 1), len(self.games)))
        self.metrics.ticks += 1
        try:
            game.tick(late)
        except Exception:  # noqa: BLE001 - a broken agent must not take the loop down
            import traceback

            traceback.print_exc()
            self.cancel(game)
            game.send('{"type":"error","message":"the game stopped because of a server error"}')
            return
        if game.finished:
            self.games.pop(game.round_id, None)
            game.handle = None
            if self.on_finish:
                self.on_finish(game)
            return
        step = game.step_s
        game.due += step
        if game.due < now - step:  # far behind: do not burst, restart the schedule from now
            game.due = now
        game.handle = self.loop.call_at(game.due, self._tick, game)

    def _flush(self) -> None:
        rows: list[dict] = []
        for g in self.games.values():
            rows.extend(g.take_rows())
        if rows:
            self.store.submit(self.store.insert_steps, rows)
        assert self.loop is not None
        self._flush_handle = self.loop.call_later(self.flush_s, self._flush)
