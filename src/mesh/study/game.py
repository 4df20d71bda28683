"""The server-authoritative game loop: every game is ticked by the one asyncio loop at its schedule.

Each game's next step is a timer (``loop.call_at``) on the shared loop, not a task: a tick pops the
human's next queued action (stay if none), asks the agent, steps the engine, records the step and
queues the new state for the browser. Lateness (actual minus scheduled tick time) is recorded per
tick. Step rows are handed to the database thread in batches every ``flush_s`` seconds.

In lockstep (simulated participants only) a game has no timer: it steps as soon as every human
playing it has sent their step, so what is played depends on the bots' seeds and the game alone.
"""

from __future__ import annotations

import asyncio
import json
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mesh.env.engine import Engine
from mesh.env.features import featurize
from mesh.env.layout import load_layout
from mesh.env.orders import OrderedEngine
from mesh.study.agent_files import agent_hash as files_agent_hash
from mesh.study.agent_files import build_agent
from mesh.study.clock import WALL_CLOCK, Clock
from mesh.study.controls import Controls
from mesh.study.record import RoundRecord

_ENGINES: dict[tuple[str, str], Engine] = {}


def engine_for(layout: str, rules: str) -> Engine:
    key = (layout, rules)
    if key not in _ENGINES:
        _ENGINES[key] = Engine(load_layout(layout), rules=rules)
    return _ENGINES[key]


def orders_for(cfg, layout: str, agent_index: int | None) -> OrderedEngine | None:  # noqa: ANN001 - a StudyConfig
    """The order layer of a round on ``layout`` when the study config gives it orders, else None
    (``agent_index``: the agent's chef; None in a human-human round)."""
    spec = cfg.orders_for(layout)
    if spec is None:
        return None
    return OrderedEngine(engine_for(layout, cfg.rules), seer=spec.seer_chef(agent_index), kinds=spec.kinds,
                         value=spec.value)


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


class Game(RoundRecord):
    """One round (or the tutorial) between a participant and an agent."""

    def __init__(self, *, round_id: int, participant_id: int, stage_index: int, stage: dict, layout: str,
                 agent: str, agent_index: int, n_steps: int, step_s: float, rules: str, seed: int,
                 send: Callable[[str], None], clock: Clock = WALL_CLOCK,
                 lockstep: bool = False, orders: OrderedEngine | None = None):
        super().__init__(round_id=round_id, participant_ids=[participant_id], engine=engine_for(layout, rules),
                         n_steps=n_steps, step_s=step_s, clock=clock, lockstep=lockstep, orders=orders,
                         order_seed=seed)
        self.participant_id = participant_id
        self.stage_index = stage_index
        self.stage = stage
        self.kind = stage["kind"]
        self.agent_name = agent
        # the hash of the files this round's agent was really built from (stored with the round; the
        # server's start record has the warm-up's, which differs only if a library file was replaced)
        self.agent, files = build_agent(agent, self.layout, seed=seed)
        self.agent_hash = files_agent_hash(self.agent, files)
        self.agent_index = agent_index
        self.human_index = 1 - agent_index
        self.agent.reset(self.layout, agent_index)
        self._send = send
        self.controls = Controls(now=lambda: clock.now(participant_id))  # the participant's keyboard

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

    def send(self, msg: str) -> None:
        self._send(msg)

    def send_frame(self) -> None:
        """To the participant's browser (with the order only if the participant is the seer)."""
        self._send(self.message(chef=self.human_index))

    def joint_action(self) -> tuple[np.ndarray, list]:
        joint = np.zeros((1, 2), np.int64)
        joint[0, self.human_index] = self.controls.next_action()
        # with orders the agent sees what it would in training: the 96 features and the order, which
        # only the seer's row shows (OrderedEngine.featurize)
        obs = featurize(self.layout, self.state) if self.orders is None else self.orders.featurize(self.state)
        joint[0, self.agent_index] = int(self.agent.act(self.state, obs)[0])
        return joint, self.controls.take_keys()

    def observe(self, joint: np.ndarray, res) -> list | None:  # noqa: ANN001
        self.agent.observe(joint, res)
        return self.agent.beliefs()

    def done(self) -> bool:
        return self.t >= self.n_steps or (self.kind == "tutorial" and self.soups >= 1)

    def result(self, min_key_presses: int) -> dict:
        """The round's summary for the rounds table (fluency per docs/fluency.md)."""
        flagged = self.kind == "round" and self.key_presses < min_key_presses
        return {**self.played(self.controls), "flagged": flagged, **self.fluency(self.human_index)}

    def focus_record(self) -> dict:
        return self.controls.focus_record()

    def played(self, controls) -> dict:  # noqa: ANN001 - a mesh.study.controls.Controls
        """:meth:`RoundRecord.played` and the agent's artefact hash (every stored round gets it)."""
        return {**super().played(controls), "agent_hash": self.agent_hash}

    def summaries(self) -> list[tuple[int, dict]]:
        return [(self.round_id, self.played(self.controls))]

    def store_abort(self, store) -> None:  # noqa: ANN001
        """Kept as an aborted attempt with every step played (see :meth:`Scheduler.cancel`)."""
        store.submit(store.abort_round, self.round_id, self.take_rows(), self.played(self.controls))


STOPPED = json.dumps({"type": "error", "message": (
    "The round stopped because of a problem on the study server. It is kept, and it can be played again "
    "from the beginning.")})


class Scheduler:
    """Ticks all games on the running loop and batches their step rows to the database."""

    def __init__(self, store, flush_s: float = 1.0, on_finish: Callable[[RoundRecord], None] | None = None):
        self.store = store
        self.flush_s = flush_s
        self.games: dict[int, RoundRecord] = {}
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

    def add(self, game: RoundRecord, delay_s: float) -> None:
        """Schedule ``game``'s first step in ``delay_s`` (a lockstep game waits for its players instead)."""
        assert self.loop is not None
        self.games[game.round_id] = game
        self.metrics.max_games = max(self.metrics.max_games, len(self.games))
        if game.lockstep:
            return
        game.due = self.loop.time() + delay_s
        game.handle = self.loop.call_at(game.due, self._tick, game)

    def step_request(self, game: RoundRecord, player: int, t: int) -> None:
        """Lockstep: ``player`` has sent everything for step ``t``; the game steps once all have.
        A request for another step than the game's next is ignored."""
        if not game.lockstep or game.finished or game.cancelled or t != game.t or game.round_id not in self.games:
            return
        game.ready.add(player)
        if len(game.ready) >= game.humans:
            self._step(game, 0.0)

    def cancel(self, game: RoundRecord) -> None:
        """Stop a game that did not finish; it is stored as an aborted attempt with every step played."""
        if game.handle:
            game.handle.cancel()
        game.cancelled = True
        if self.games.pop(game.round_id, None) is not None and not game.finished:
            game.store_abort(self.store)

    def _tick(self, game: RoundRecord) -> None:
        assert self.loop is not None
        if game.cancelled:
            return
        now = self.loop.time()
        late = (now - game.due) * 1000.0
        self.metrics.lateness_ms.append(late)
        if late > 15.0:
            self.metrics.spikes.append((round(now, 3), round(late, 1), len(self.games)))
        if not self._step(game, late):
            return
        step = game.step_s
        game.due += step
        if game.due < now - step:  # far behind: do not burst, restart the schedule from now
            game.due = now
        game.handle = self.loop.call_at(game.due, self._tick, game)

    def _step(self, game: RoundRecord, late: float) -> bool:
        """One step of ``game``; False when it has ended (finished, or stopped by an error)."""
        self.metrics.ticks += 1
        try:
            game.tick(late)
        except Exception:  # noqa: BLE001 - a broken agent must not take the loop down
            traceback.print_exc()
            self.cancel(game)
            game.send(STOPPED)
            return False
        if game.finished:
            self.games.pop(game.round_id, None)
            game.handle = None
            if self.on_finish:
                self.on_finish(game)
            return False
        return True

    def _flush(self) -> None:
        rows: list[dict] = []
        summaries: list[tuple[int, dict]] = []
        for g in self.games.values():
            rows.extend(g.take_rows())
            summaries.extend(g.summaries())
        if rows or summaries:
            self.store.submit(self.store.insert_steps, rows, summaries)
        assert self.loop is not None
        self._flush_handle = self.loop.call_later(self.flush_s, self._flush)
