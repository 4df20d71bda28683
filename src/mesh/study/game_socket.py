"""The game's WebSocket (``/ws``): one participant's connection, their key presses, and the
human-agent rounds it starts and stores (pair rounds go through :class:`mesh.study.lobby.Lobby`).

Client messages: ``start`` (play the current round with its agent), ``join`` (wait for a partner),
``key``/``down``/``up`` (a press, a held key, its release), ``focus``, ``ping``, and in lockstep
simulations ``step`` (everything for step ``t`` is sent; the game steps once all its players have).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import sys
import time
from collections.abc import Callable

from starlette.websockets import WebSocket, WebSocketDisconnect

from mesh.study.connection import Connection
from mesh.study.db import Conflict
from mesh.study.game import Game, orders_for
from mesh.study.lobby import (
    ALREADY_PLAYED,
    NO_ROUND,
    SAVE_FAILED,
    SERVER_FULL,
    START_DELAY_S,
    Lobby,
    current_stage,
)
from mesh.study.pairs import PairGame, PairSide
from mesh.study.protocol import layout_message
from mesh.study.record import RoundRecord
from mesh.study.state import StudyState

MAX_WS_TEXT = 2048
MAX_BAD_MESSAGES = 20
MAX_MESSAGES_PER_S = 60
KEY_NAMES = {"ArrowUp", "ArrowDown", "ArrowRight", "ArrowLeft", " ", "Space", "bot"}
FOCUS_EVENTS = {"blur", "focus", "hidden", "visible"}
KEY_KINDS = ("key", "down", "up", "step")  # counted against the key budget
ROUND_FAILED = json.dumps({"type": "error", "message": (
    "The round could not start because of a problem on the study server; please press Start to try "
    "again, and tell the researcher if it happens again.")})


class RateLimiter:
    """Per-connection budgets per second: keys (and lockstep steps) up to ``keys_per_s``, other
    messages up to 5. ``now`` is the clock the seconds are counted on (the participant's simulated
    time in lockstep, so a fast bot is never throttled by how fast the machine is)."""

    def __init__(self, keys_per_s: float, now: Callable[[], float] = time.monotonic):
        self.limits = {"key": keys_per_s}
        self.now = now
        self.window = -1e18
        self.counts: dict[str, int] = {}

    def allow(self, kind) -> bool:  # noqa: ANN001
        now = self.now()
        if now - self.window >= 1.0:
            self.window, self.counts = now, {}
        k = "key" if kind in KEY_KINDS else "other"
        self.counts[k] = self.counts.get(k, 0) + 1
        return self.counts[k] <= self.limits.get(k, 5)

    def tolerable(self, kind) -> bool:  # noqa: ANN001
        """Over budget: dropped, and counted as bad once far over it."""
        k = "key" if kind in KEY_KINDS else "other"
        return self.counts[k] <= 3 * self.limits.get(k, 5)


def _valid_time(ts: object) -> bool:
    return isinstance(ts, int | float) and not isinstance(ts, bool) and ts == ts and abs(ts) <= 1e15


class GameSocket:
    """The ``/ws`` handler and the human-agent rounds it plays."""

    def __init__(self, study: StudyState, lobby: Lobby):
        self.study = study
        self.lobby = lobby

    async def websocket(self, ws: WebSocket) -> None:
        study = self.study
        token = ws.query_params.get("token", "")
        p = await study.store.call(study.store.participant, None, token) if 0 < len(token) <= 100 else None
        if p is None:
            await ws.close(code=1008)
            return
        await ws.accept()
        conn = Connection(ws, p["id"])
        old = study.conns.get(p["id"])
        if old is not None:  # the study opened in another tab: that one is told and closed
            self.drop_game(old)
            old.push('{"type":"replaced"}')
            old.push(None)
        study.conns[p["id"]] = conn
        study.touch(p["id"])
        conn.sender = asyncio.create_task(conn.send_loop())
        bad = 0
        keys_per_s = max(MAX_MESSAGES_PER_S, 4.0 * 1000.0 / study.cfg.step_ms)
        limiter = (RateLimiter(keys_per_s, now=lambda: study.clock.now(conn.pk)) if study.cfg.lockstep
                   else RateLimiter(keys_per_s))
        try:
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    break
                ok = await self._handle(conn, msg.get("text"), limiter)
                if not ok:
                    bad += 1
                    if bad > MAX_BAD_MESSAGES:
                        break
        except (WebSocketDisconnect, RuntimeError):
            pass
        finally:
            self.drop_game(conn)
            conn.closed = True
            if study.conns.get(p["id"]) is conn:
                del study.conns[p["id"]]
            if conn.sender:
                conn.sender.cancel()
            with contextlib.suppress(Exception):
                await ws.close(code=1008 if bad > MAX_BAD_MESSAGES else 1000)

    def drop_game(self, conn: Connection) -> None:
        """``conn`` stops playing: out of the lobby, an unfinished game cancelled (a pair's partner told)."""
        self.lobby.leave(conn)
        if isinstance(conn.game, PairSide):
            side, conn.game = conn.game, None
            self.lobby.partner_left(side)
            return
        if conn.game is not None and not conn.game.finished:
            self.study.scheduler.cancel(conn.game)
        conn.game = None

    async def _handle(self, conn: Connection, text: str | None, limiter: RateLimiter) -> bool:
        """Handle one client message; False if it was malformed (or a flood)."""
        if not isinstance(text, str) or len(text) > MAX_WS_TEXT:
            return False
        try:
            msg = json.loads(text)
        except (ValueError, RecursionError):
            return False
        if not isinstance(msg, dict):
            return False
        kind = msg.get("type")
        if not limiter.allow(kind):
            return limiter.tolerable(kind)
        if kind in ("key", "down", "up"):
            a, key, ts = msg.get("a"), msg.get("k", "bot"), msg.get("ts", 0)
            if not isinstance(a, int) or isinstance(a, bool) or not 0 <= a <= 5 or key not in KEY_NAMES or not _valid_time(ts):
                return False
            game = conn.game
            if game is not None and not game.finished:
                if kind == "up":
                    game.release(a, key, float(ts))
                else:
                    game.key(a, key, float(ts), hold=kind == "down")
            return True
        if kind == "step":
            t = msg.get("t")
            if not isinstance(t, int) or isinstance(t, bool):
                return False
            if conn.game is not None:
                game, player = (conn.game.game, conn.game.player) if isinstance(conn.game, PairSide) else (conn.game, 0)
                self.study.scheduler.step_request(game, player, t)
            return True
        if kind == "focus":
            ev = msg.get("e")
            if ev not in FOCUS_EVENTS:
                return False
            if conn.game is not None and not conn.game.finished:
                conn.game.focus(ev)
            return True
        if kind == "start":
            await self._start(conn)
            return True
        if kind == "join":
            await self.lobby.join(conn)
            return True
        if kind == "ping":
            conn.push('{"type":"pong"}')
            return True
        return False

    async def _start(self, conn: Connection) -> None:
        """Open the participant's current round (or tutorial) with its agent and start the game."""
        self.drop_game(conn)
        study, cfg = self.study, self.study.cfg
        st = study.store
        p = await st.call(st.participant, None, None, conn.pk)
        i, stage = current_stage(p)
        if stage["kind"] not in ("round", "tutorial"):
            conn.push(NO_ROUND)
            return
        if len(study.scheduler.games) >= cfg.max_games:
            conn.push(SERVER_FULL)
            return
        ai = int(stage.get("agent_index", cfg.agent_index))
        n_steps = cfg.round_steps if stage["kind"] == "round" else cfg.tutorial_steps
        # the warm-up's hash until the game stores the one of the files its agent was built from
        agent_hash = study.agent_hashes.get(f"{stage['agent']}@{stage['layout']}", "")
        values = {"kind": stage["kind"], "layout": stage["layout"], "agent": stage["agent"],
                  "label": stage.get("label", ""), "agent_index": ai, "round_index": stage.get("round_index"),
                  "layout_position": stage.get("layout_position"), "step_ms": cfg.step_ms, "run_id": study.run_id,
                  "agent_hash": agent_hash}
        round_id = None
        try:
            round_id = await st.call(st.start_round, conn.pk, i, values)
            self._open(conn, round_id, i, stage, ai, n_steps)
        except Conflict:
            conn.push(ALREADY_PLAYED)
        except Exception as exc:  # noqa: BLE001 - the round ends with a sentence, the connection stays
            print(f"mesh study: round {round_id} could not start ({type(exc).__name__}: {exc})", file=sys.stderr)
            if round_id is not None:
                st.submit(st.abort_round, round_id)  # the attempt is kept, aborted
            conn.game = None
            conn.push(ROUND_FAILED)

    def _open(self, conn: Connection, round_id: int, i: int, stage: dict, ai: int, n_steps: int) -> None:
        """Start the game of the stored attempt ``round_id`` (:meth:`_start` handles a failure)."""
        study, cfg = self.study, self.study.cfg
        st = study.store
        if not study.is_live(conn):
            st.submit(st.abort_round, round_id)
            return
        game = Game(round_id=round_id, participant_id=conn.pk, stage_index=i, stage=stage,
                    layout=stage["layout"], agent=stage["agent"], agent_index=ai, n_steps=n_steps,
                    step_s=cfg.step_s, rules=cfg.rules, seed=cfg.agent_seed * 1_000_003 + round_id,
                    send=conn.push, clock=study.clock, lockstep=cfg.lockstep,
                    orders=orders_for(cfg, stage["layout"], ai))
        conn.game = game
        hello = {"type": "round", "kind": stage["kind"], "stage_index": i, "label": stage.get("label", ""),
                 "layout": layout_message(game.layout), "agent_index": ai,
                 "human_index": game.human_index, "n_steps": n_steps, "step_ms": cfg.step_ms,
                 "starts_in_ms": START_DELAY_S * 1000, "lockstep": cfg.lockstep}
        if game.seen_order(game.human_index):
            hello["sees_order"] = True  # the frames will carry the order: the page draws its card
        conn.push(json.dumps(hello))
        conn.push(game.message(chef=game.human_index))
        study.scheduler.add(game, START_DELAY_S)

    def on_finish(self, game: RoundRecord) -> None:
        """The scheduler's call when a game has played its last step: store it (a task)."""
        self.study.spawn(self.lobby.finish(game) if isinstance(game, PairGame) else self._finish(game))

    async def _finish(self, game: Game) -> None:
        st = self.study.store
        result = game.result(self.study.cfg.min_key_presses)
        rows = game.take_rows()
        try:
            new_stage = await st.call(st.finish_round, game.round_id, game.participant_id, game.stage_index,
                                      rows, result)
        except Exception as exc:  # noqa: BLE001
            print(f"mesh study: could not store round {game.round_id}: {exc}", file=sys.stderr)
            st.submit(st.abort_round, game.round_id, rows, game.played(game.controls))  # kept, aborted
            game.send(SAVE_FAILED)
            return
        game.send(json.dumps({"type": "done", "kind": game.kind, "soups": result["soups"],
                              "stage_index": new_stage}))

