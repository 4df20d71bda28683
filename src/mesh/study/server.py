"""The study server: a Starlette ASGI app (HTTP API, researcher view, WebSocket game) on uvicorn.

Routes: ``/`` the participant page, ``/static/<file>`` its assets (served from memory, loaded once
from the package, plus the kitchen's sprite sheet of :func:`mesh.env.sprites.atlas`: no
request path reaches the file system), ``/healthz``, ``/api/session``, ``/api/state``,
``/api/submit``, ``/ws`` (the game), ``/admin`` (+ ``/admin/progress.json``, ``/admin/metrics``,
``/admin/export.zip``, ``POST /admin/unlock`` and ``/admin/reset``), which need the admin token.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import hmac
import json
import re
import secrets
import sys
import time
from collections import deque
from importlib import resources
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, PlainTextResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from mesh.study.admin import admin_html
from mesh.study.config import StudyConfig, new_token
from mesh.study.db import Conflict, Refused, Store
from mesh.study.design import balance_counts, condition_for, condition_order, plan_for
from mesh.study.game import Game, Scheduler, engine_for
from mesh.study.pairs import HUMAN, PairGame, PairSide
from mesh.study.protocol import encode_state, layout_message

PID_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")
MAX_BODY = 16 * 1024
MAX_WS_TEXT = 2048
MAX_BAD_MESSAGES = 20
MAX_MESSAGES_PER_S = 60
KEY_NAMES = {"ArrowUp", "ArrowDown", "ArrowRight", "ArrowLeft", " ", "Space", "bot"}
ARROWS = ("ArrowUp", "ArrowDown", "ArrowRight", "ArrowLeft")
FOCUS_EVENTS = {"blur", "focus", "hidden", "visible"}
START_DELAY_S = 0.5
CONTENT_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
                 ".css": "text/css; charset=utf-8", ".svg": "image/svg+xml", ".png": "image/png"}
SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff", "X-Frame-Options": "DENY", "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
    "Content-Security-Policy": "default-src 'self'; connect-src 'self' ws: wss:; img-src 'self' data:; "
                               "style-src 'self'; script-src 'self'; frame-ancestors 'none'; form-action 'self'",
}


class BadRequest(Exception):
    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


def _static_files() -> dict[str, tuple[bytes, str]]:
    """The page's files from the package, and the sprite atlas of ``mesh data show``'s art."""
    from mesh.env.render import sprite_atlas_png
    from mesh.env.sprites import atlas

    files: dict[str, tuple[bytes, str]] = {}
    folder = resources.files("mesh.study") / "static"
    for entry in folder.iterdir():
        suffix = "." + entry.name.rsplit(".", 1)[-1] if "." in entry.name else ""
        if entry.is_file() and suffix in CONTENT_TYPES and entry.name != "study.toml":
            files[entry.name] = (entry.read_bytes(), CONTENT_TYPES[suffix])
    files["sprites.png"] = (sprite_atlas_png(), "image/png")
    files["sprites.json"] = (json.dumps(atlas()[1]).encode(), "application/json")
    return files


def _json(data: Any, status: int = 200) -> JSONResponse:
    return JSONResponse(data, status_code=status, headers=SECURITY_HEADERS)


def _error(status: int, message: str) -> JSONResponse:
    return _json({"error": message}, status)


async def _read_body(request: Request) -> bytes:
    """The request body, at most ``MAX_BODY`` bytes (else 413), however it is sent."""
    length = request.headers.get("content-length")
    if length is not None and (not length.isdigit() or int(length) > MAX_BODY):
        raise BadRequest(413, "request body too large")
    body = b""
    async for chunk in request.stream():
        body += chunk
        if len(body) > MAX_BODY:
            raise BadRequest(413, "request body too large")
    return body


async def _read_json(request: Request) -> dict:
    body = await _read_body(request)
    try:
        data = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise BadRequest(400, "the body must be a JSON object") from None
    if not isinstance(data, dict):
        raise BadRequest(400, "the body must be a JSON object")
    return data


async def _read_form(request: Request) -> dict[str, str]:
    """A small urlencoded form (the researcher view's buttons), parsed with the standard library."""
    from urllib.parse import parse_qs

    body = await _read_body(request)
    try:
        return {k: v[0] for k, v in parse_qs(body.decode("utf-8"), max_num_fields=10).items()}
    except (UnicodeDecodeError, ValueError):
        raise BadRequest(400, "the body must be a form") from None


class _TokenBucket:
    """At most ``per_minute`` events a minute on average, bursts up to ``per_minute``."""

    def __init__(self, per_minute: int):
        self.capacity = float(per_minute)
        self.tokens = float(per_minute)
        self.rate = per_minute / 60.0
        self.last = time.monotonic()

    def take(self) -> bool:
        now = time.monotonic()
        self.tokens = min(self.capacity, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class _RateLimiter:
    """Per-connection budgets per second: keys up to ``keys_per_s``, other messages up to 5."""

    def __init__(self, keys_per_s: float):
        self.limits = {"key": keys_per_s}
        self.window = 0.0
        self.counts: dict[str, int] = {}

    def allow(self, kind) -> bool:
        now = time.monotonic()
        if now - self.window >= 1.0:
            self.window, self.counts = now, {}
        k = kind if kind == "key" else "other"
        self.counts[k] = self.counts.get(k, 0) + 1
        return self.counts[k] <= self.limits.get(k, 5)

    def tolerable(self, kind) -> bool:
        """Over budget: dropped, and counted as bad once far over it."""
        k = kind if kind == "key" else "other"
        return self.counts[k] <= 3 * self.limits.get(k, 5)


class Connection:
    """One participant's WebSocket: an outbox drained by a sender task, and the game being played.

    A slow client loses frames (the newest is dropped once 64 wait), never control messages.
    """

    MAX_QUEUED = 64

    def __init__(self, ws: WebSocket, pk: int):
        self.ws = ws
        self.pk = pk
        self.outbox: deque[str | None] = deque()
        self.wake = asyncio.Event()
        self.game: Game | None = None
        self.sender: asyncio.Task | None = None
        self.closed = False

    def push(self, msg: str | None) -> None:
        if self.closed:
            return
        if msg is not None and len(self.outbox) >= self.MAX_QUEUED and msg.startswith('{"type":"s"'):
            return
        self.outbox.append(msg)
        self.wake.set()

    async def send_loop(self) -> None:
        try:
            while True:
                if not self.outbox:
                    self.wake.clear()
                    await self.wake.wait()
                    continue
                msg = self.outbox.popleft()
                if msg is None:
                    await self.ws.close(code=4000)
                    return
                await self.ws.send_text(msg)
        except Exception:  # noqa: BLE001 - a dead socket ends the sender quietly
            self.closed = True


class StudyApp:
    """State shared by the handlers: config, store, scheduler and live connections."""

    def __init__(self, cfg: StudyConfig, db_url: str, quiet: bool = False):
        self.cfg = cfg
        self.db_url = db_url
        self.quiet = quiet
        self.admin_token = cfg.resolved_admin_token()
        self.store: Store | None = None
        self.scheduler: Scheduler | None = None
        self.conns: dict[int, Connection] = {}
        self.static = _static_files()
        self.finishing: set[asyncio.Task] = set()
        self.allowed = cfg.allowed_pids()
        self.new_sessions = _TokenBucket(cfg.new_sessions_per_minute)
        self.run_id: int | None = None
        # the lobby of human-human rounds: participant id -> (connection, joined at, time-out timer),
        # first come first served in insertion order
        self.lobby: dict[int, tuple[Connection, float, asyncio.TimerHandle]] = {}
        self.agent_hashes: dict[str, str] = {}
        self._initial: dict[str, dict] = {}

    # -- lifecycle ------------------------------------------------------------------------------
    @contextlib.asynccontextmanager
    async def lifespan(self, _app):
        self.store = Store(self.db_url)
        if not _WARM:
            await asyncio.get_running_loop().run_in_executor(None, warm_up, self.cfg)
        self.agent_hashes = dict(_WARM)
        from mesh import __version__

        self.run_id = self.store.record_run(__version__, self.cfg.public_settings(), self.agent_hashes,
                                            layout_texts(self.cfg))
        gc.collect()
        gc.freeze()  # long-lived objects (numba, numpy, the app) leave the collector's generations
        gc.set_threshold(20_000, 20, 20)
        recovered = self.store.recover()
        self.scheduler = Scheduler(self.store, flush_s=self.cfg.flush_s, on_finish=self._on_finish)
        self.scheduler.start()
        gc.callbacks.append(self.scheduler.metrics.gc_callback)
        if not self.admin_token:
            self.admin_token = secrets.token_urlsafe(18)
            print(f"mesh study: admin token (set admin_token or MESH_STUDY_ADMIN_TOKEN to fix it): "
                  f"{self.admin_token}", file=sys.stderr, flush=True)
        if recovered and not self.quiet:
            print(f"mesh study: {recovered} interrupted round(s) kept as aborted attempts; they will be "
                  f"played again.", file=sys.stderr, flush=True)
        try:
            yield
        finally:
            self.scheduler.stop()
            if self.finishing:
                await asyncio.gather(*self.finishing, return_exceptions=True)
            await asyncio.get_running_loop().run_in_executor(None, self.store.close)

    # -- participants ---------------------------------------------------------------------------
    def _code(self) -> str:
        return self.cfg.completion_code or secrets.token_hex(4).upper()

    async def _auth(self, request: Request) -> dict:
        auth = request.headers.get("authorization", "")
        token = auth[7:].strip() if auth.lower().startswith("bearer ") else ""
        if not token or len(token) > 100:
            raise BadRequest(401, "missing or invalid session token")
        p = await self.store.call(self.store.participant, None, token)
        if p is None:
            raise BadRequest(401, "missing or invalid session token")
        return p

    def _initial_state(self, layout: str) -> dict:
        if layout not in self._initial:
            eng = engine_for(layout, self.cfg.rules)
            self._initial[layout] = {"layout": layout_message(eng.layout), "state": encode_state(eng.reset(1))}
        return self._initial[layout]

    def _public_stage(self, plan: list[dict], i: int, p: dict) -> dict:
        st = plan[i]
        cfg = self.cfg
        out: dict[str, Any] = {"kind": st["kind"]}
        if st["kind"] == "pair":
            out.update(label="", pair_index=st["pair_index"], seconds=cfg.round_s, human_index=None,
                       lobby_timeout_s=cfg.lobby_timeout_s, **self._initial_state(st["layout"]))
        elif st["kind"] in ("round", "tutorial"):
            ai = int(st.get("agent_index", cfg.agent_index))
            out.update(label=st.get("label", ""), round_index=st.get("round_index"),
                       seconds=(cfg.round_s if st["kind"] == "round" else cfg.tutorial_s),
                       human_index=1 - ai, **self._initial_state(st["layout"]))
        elif st["kind"] == "likert":
            out.update(label=st["label"], items=[q.replace("{label}", st["label"]) for q in cfg.likert])
        elif st["kind"] == "preference":
            out.update(question=cfg.preference_question, options=[o["label"] for o in st["options"]])
        elif st["kind"] == "consent":
            out.update(text=cfg.consent_text)
        elif st["kind"] == "instructions":
            out.update(text=cfg.instructions_text)
        elif st["kind"] == "demographics":
            out.update(gender_options=list(cfg.gender_options), min_age=cfg.min_age, max_age=cfg.max_age)
        elif st["kind"] == "check":
            out.update(min_width=cfg.min_screen_width)
        elif st["kind"] == "done":
            code = p["completion_code"]
            url = cfg.redirect_url.replace("{code}", code).replace("{pid}", p["pid"])
            out.update(code=code, redirect=url, debrief=cfg.debrief_text, ended=ENDED_NOTES.get(p.get("ended") or "", ""))
        return out

    def _state_payload(self, p: dict) -> dict:
        plan = json.loads(p["plan"])
        i = min(int(p["stage"]), len(plan) - 1)
        n_rounds = sum(1 for s in plan if s["kind"] in ("round", "pair"))
        done_rounds = sum(1 for s in plan[:i] if s["kind"] in ("round", "pair"))
        return {"pid": p["pid"], "stage_index": i, "n_stages": len(plan), "stage": self._public_stage(plan, i, p),
                "rounds_done": done_rounds, "rounds_total": n_rounds, "title": self.cfg.title,
                "step_ms": self.cfg.step_ms}

    def _touch(self, pk: int) -> None:
        self.store.submit(self.store.touch, pk)

    async def session(self, request: Request) -> Response:
        data = await _read_json(request)
        pid, token = data.get("pid"), data.get("token")
        if pid is not None and (not isinstance(pid, str) or not PID_RE.match(pid)):
            raise BadRequest(400, "a participant id has 1 to 64 letters, digits, '.', '_' or '-'")
        if token is not None and (not isinstance(token, str) or len(token) > 100):
            raise BadRequest(400, "invalid session token")
        ids = {}
        for key in ("study_id", "session_id"):
            v = data.get(key) or ""
            if not isinstance(v, str) or (v and not PID_RE.match(v)):
                raise BadRequest(400, f"{key} has 1 to 64 letters, digits, '.', '_' or '-'")
            ids[key] = v
        st = self.store
        p = None
        if pid:
            p = await st.call(st.participant, pid)
            if p is not None and p["token_hash"] == "":
                token = new_token()  # unlocked by the researcher: this browser takes the session over
                await st.call(st.set_token, p["id"], token)
            elif p is not None and not (token and hmac.compare_digest(p["token_hash"], _hash(token))):
                raise BadRequest(403, "This participant id is already in use in another browser or on another "
                                      "device. Please continue there, or ask the researcher to unlock it.")
        elif token:
            p = await st.call(st.participant, None, token)
        if p is None:
            p = await self._new_participant(pid, ids)
            token = p.pop("_token")
        else:
            self._touch(p["id"])
        return _json({"token": token, **self._state_payload(p)})

    async def _new_participant(self, pid: str | None, ids: dict) -> dict:
        cfg = self.cfg
        if cfg.require_pid and not pid:
            raise BadRequest(400, "Please open this study from the link on the recruiting platform "
                                  "(the link carries your participant id).")
        if self.allowed is not None and pid not in self.allowed:
            raise BadRequest(403, "This participant id is not on the list of invited participants.")
        if not self.new_sessions.take():
            raise BadRequest(429, "Many people are starting right now; please try again in a minute.")
        token = new_token()
        pid = pid or "p-" + secrets.token_hex(6)
        st = self.store
        try:
            p = await st.call(lambda: st.create_participant(
                pid, token, lambda n: plan_for(cfg, n), condition_order, self._code,
                lambda n: condition_for(cfg, n), timeout_s=cfg.slot_timeout_min * 60.0, cap=cfg.max_participants,
                study_id=ids["study_id"], session_id=ids["session_id"]))
        except Refused as exc:
            raise BadRequest(503, str(exc)[0].upper() + str(exc)[1:]) from None
        except Exception:  # noqa: BLE001 - a racing duplicate pid
            raise BadRequest(403, "This participant id is already in use in another browser or on another "
                                  "device. Please continue there, or ask the researcher to unlock it.") from None
        p["_token"] = token
        return p

    async def state(self, request: Request) -> Response:
        p = await self._auth(request)
        self._touch(p["id"])
        return _json(self._state_payload(p))

    async def submit(self, request: Request) -> Response:
        p = await self._auth(request)
        data = await _read_json(request)
        idx, kind, answer = data.get("stage_index"), data.get("kind"), data.get("answer", {})
        if not isinstance(idx, int) or isinstance(idx, bool) or not isinstance(kind, str) or not isinstance(answer, dict):
            raise BadRequest(400, "a submission needs stage_index (int), kind (str) and answer (object)")
        plan = json.loads(p["plan"])
        if not 0 <= idx < len(plan):
            raise BadRequest(409, "no such stage")
        payload = _validate_answer(self.cfg, plan[idx], kind, answer)
        try:
            new, dup = await self.store.call(self.store.submit_answer, p["id"], idx, kind, payload)
        except Conflict as exc:
            raise BadRequest(409, str(exc)) from None
        p = await self.store.call(self.store.participant, None, None, p["id"])
        return _json({"ok": True, "duplicate": dup, **self._state_payload(p)})

    # -- the game -------------------------------------------------------------------------------
    async def websocket(self, ws: WebSocket) -> None:
        token = ws.query_params.get("token", "")
        p = await self.store.call(self.store.participant, None, token) if 0 < len(token) <= 100 else None
        if p is None:
            await ws.close(code=1008)
            return
        await ws.accept()
        conn = Connection(ws, p["id"])
        old = self.conns.get(p["id"])
        if old is not None:  # the study opened in another tab: that one is told and closed
            self._drop_game(old)
            old.push('{"type":"replaced"}')
            old.push(None)
        self.conns[p["id"]] = conn
        self._touch(p["id"])
        conn.sender = asyncio.create_task(conn.send_loop())
        bad = 0
        limiter = _RateLimiter(max(MAX_MESSAGES_PER_S, 4.0 * 1000.0 / self.cfg.step_ms))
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
            self._drop_game(conn)
            conn.closed = True
            if self.conns.get(p["id"]) is conn:
                del self.conns[p["id"]]
            if conn.sender:
                conn.sender.cancel()
            with contextlib.suppress(Exception):
                await ws.close(code=1008 if bad > MAX_BAD_MESSAGES else 1000)

    def _drop_game(self, conn: Connection) -> None:
        self._leave_lobby(conn)
        if isinstance(conn.game, PairSide):
            side, conn.game = conn.game, None
            self._partner_left(side)
            return
        if conn.game is not None and not conn.game.finished:
            self.scheduler.cancel(conn.game)
        conn.game = None

    async def _handle(self, conn: Connection, text: str | None, limiter: _RateLimiter) -> bool:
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
        if not limiter.allow("key" if kind in ("key", "down", "up") else kind):
            return limiter.tolerable("key" if kind in ("key", "down", "up") else kind)
        if kind in ("key", "down", "up"):
            a, key, ts = msg.get("a"), msg.get("k", "bot"), msg.get("ts", 0)
            if (not isinstance(a, int) or isinstance(a, bool) or not 0 <= a <= 5 or key not in KEY_NAMES
                    or not isinstance(ts, int | float) or isinstance(ts, bool) or ts != ts or abs(ts) > 1e15):
                return False
            game = conn.game
            if game is not None and not game.finished:
                if kind == "up":
                    game.release(a, key, float(ts))
                else:
                    game.key(a, key, float(ts), hold=kind == "down")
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
            await self._join(conn)
            return True
        if kind == "ping":
            conn.push('{"type":"pong"}')
            return True
        return False

    async def _start(self, conn: Connection) -> None:
        self._drop_game(conn)
        st = self.store
        p = await st.call(st.participant, None, None, conn.pk)
        plan = json.loads(p["plan"])
        i = int(p["stage"])
        stage = plan[min(i, len(plan) - 1)]
        if stage["kind"] not in ("round", "tutorial"):
            conn.push('{"type":"error","message":"there is no round to play now"}')
            return
        if len(self.scheduler.games) >= self.cfg.max_games:
            conn.push('{"type":"error","message":"the server is full; please try again in a minute"}')
            return
        cfg = self.cfg
        ai = int(stage.get("agent_index", cfg.agent_index))
        n_steps = cfg.round_steps if stage["kind"] == "round" else cfg.tutorial_steps
        agent_hash = self.agent_hashes.get(f"{stage['agent']}@{stage['layout']}", "")
        values = {"kind": stage["kind"], "layout": stage["layout"], "agent": stage["agent"],
                  "label": stage.get("label", ""), "agent_index": ai, "round_index": stage.get("round_index"),
                  "layout_position": stage.get("layout_position"), "step_ms": cfg.step_ms, "run_id": self.run_id,
                  "agent_hash": agent_hash}
        try:
            round_id = await st.call(st.start_round, conn.pk, i, values)
        except Conflict:
            conn.push('{"type":"error","message":"this round was already played"}')
            return
        if conn.closed or self.conns.get(conn.pk) is not conn:
            st.submit(st.abort_round, round_id)
            return
        game = Game(round_id=round_id, participant_id=conn.pk, stage_index=i, stage=stage,
                    layout=stage["layout"], agent=stage["agent"], agent_index=ai, n_steps=n_steps,
                    step_s=cfg.step_s, rules=cfg.rules, seed=cfg.agent_seed * 1_000_003 + round_id,
                    send=conn.push, agent_hash=agent_hash)
        conn.game = game
        hello = {"type": "round", "kind": stage["kind"], "stage_index": i, "label": stage.get("label", ""),
                 "layout": layout_message(game.layout), "agent_index": ai,
                 "human_index": game.human_index, "n_steps": n_steps, "step_ms": cfg.step_ms,
                 "starts_in_ms": START_DELAY_S * 1000}
        conn.push(json.dumps(hello))
        conn.push(game.message())
        self.scheduler.add(game, START_DELAY_S)

    def _on_finish(self, game: Game) -> None:
        task = asyncio.get_running_loop().create_task(self._finish(game))
        self.finishing.add(task)
        task.add_done_callback(self.finishing.discard)

    async def _finish(self, game: Game | PairGame) -> None:
        if isinstance(game, PairGame):
            await self._finish_pair(game)
            return
        st = self.store
        result = game.result(self.cfg.min_key_presses)
        try:
            new_stage = await st.call(st.finish_round, game.round_id, game.participant_id, game.stage_index,
                                      game.take_rows(), result)
        except Exception as exc:  # noqa: BLE001
            print(f"mesh study: could not store round {game.round_id}: {exc}", file=sys.stderr)
            game.send('{"type":"error","message":"the round could not be saved; it will restart"}')
            return
        game.send(json.dumps({"type": "done", "kind": game.kind, "soups": result["soups"],
                              "stage_index": new_stage}))

    # -- human-human rounds -------------------------------------------------------------------
    async def _join(self, conn: Connection) -> None:
        """A participant at a ``pair`` stage asks for a partner: paired with the first one waiting
        (never with themself), else put in the lobby until one comes or the time-out ends the session."""
        if conn.game is not None and not conn.game.finished:
            return
        st = self.store
        p = await st.call(st.participant, None, None, conn.pk)
        plan = json.loads(p["plan"])
        if plan[min(int(p["stage"]), len(plan) - 1)]["kind"] != "pair":
            conn.push('{"type":"error","message":"there is no round with a partner to play now"}')
            return
        if conn.closed or self.conns.get(conn.pk) is not conn:
            return
        self._enqueue(conn)

    def _enqueue(self, conn: Connection) -> None:
        if conn.pk in self.lobby:
            return
        for pk, (other, _, _) in list(self.lobby.items()):
            if pk != conn.pk and not other.closed and self.conns.get(pk) is other:
                self._leave_lobby(other)
                task = asyncio.get_running_loop().create_task(self._start_pair(other, conn))
                self.finishing.add(task)
                task.add_done_callback(self.finishing.discard)
                return
        loop = asyncio.get_running_loop()
        timeout = self.cfg.lobby_timeout_s
        self.lobby[conn.pk] = (conn, time.time(), loop.call_later(timeout, self._lobby_timeout, conn))
        conn.push(json.dumps({"type": "lobby", "timeout_s": timeout, "waiting": len(self.lobby)}))

    def _leave_lobby(self, conn: Connection) -> None:
        entry = self.lobby.get(conn.pk)
        if entry is not None and entry[0] is conn:
            entry[2].cancel()
            del self.lobby[conn.pk]

    def _lobby_timeout(self, conn: Connection) -> None:
        if self.lobby.get(conn.pk, (None,))[0] is not conn:
            return
        del self.lobby[conn.pk]
        self._spawn(self._end_session(conn, "lobby_timeout"))

    def _spawn(self, coro) -> None:  # noqa: ANN001
        task = asyncio.get_running_loop().create_task(coro)
        self.finishing.add(task)
        task.add_done_callback(self.finishing.discard)

    async def _end_session(self, conn: Connection, reason: str) -> None:
        """The session ends early with the participant's code (lobby time-out, or a partner left
        under ``partner_left = "finish"``)."""
        st = self.store
        stage = await st.call(st.end_session, conn.pk, reason)
        conn.push(json.dumps({"type": "ended", "reason": reason, "message": ENDED_NOTES[reason],
                              "stage_index": stage}))

    async def _start_pair(self, first: Connection, second: Connection) -> None:
        """Open both rounds and start the game: the one who waited first plays chef 0, and the layout
        is the first of their plan's pair layouts that neither partner has played yet (see
        :func:`pair_layout`)."""
        st = self.store
        cfg = self.cfg
        ps = [await st.call(st.participant, None, None, c.pk) for c in (first, second)]
        stages = []
        for p in ps:
            plan = json.loads(p["plan"])
            stages.append((int(p["stage"]), plan[min(int(p["stage"]), len(plan) - 1)]))
        conns = [first, second]
        alive = [not c.closed and self.conns.get(c.pk) is c and s["kind"] == "pair" for c, (_, s) in
                 zip(conns, stages, strict=True)]
        if not all(alive) or len(self.scheduler.games) >= cfg.max_games:
            for c, ok in zip(conns, alive, strict=True):
                if ok:
                    if len(self.scheduler.games) >= cfg.max_games:
                        c.push('{"type":"error","message":"the server is full; please try again in a minute"}')
                    else:
                        self._enqueue(c)
            return
        played = await st.call(st.played_pair_layouts, [p["id"] for p in ps])
        layout = pair_layout(json.loads(ps[0]["plan"]), stages[0][1], *(played[p["id"]] for p in ps))
        sides = []
        for chef, (p, (i, stage)) in enumerate(zip(ps, stages, strict=True)):
            sides.append((p["id"], i, {"kind": "pair", "layout": layout, "agent": HUMAN, "label": "",
                                       "agent_index": 1 - chef, "round_index": stage.get("pair_index"),
                                       "layout_position": stage.get("layout_position"), "step_ms": cfg.step_ms,
                                       "run_id": self.run_id, "agent_hash": HUMAN}))
        try:
            ids = await st.call(st.start_pair, sides)
        except Conflict:
            for c in conns:
                c.push('{"type":"error","message":"this round was already played"}')
            return
        if not all(not c.closed and self.conns.get(c.pk) is c for c in conns):
            st.submit(st.abort_pair, ids)
            for c in conns:
                if not c.closed and self.conns.get(c.pk) is c:
                    c.push(json.dumps({"type": "partner_left", "message": PARTNER_LEFT[cfg.partner_left]}))
                    self._after_partner_left(c)
            return
        game = PairGame(round_ids=ids, participant_ids=[p["id"] for p in ps], stage_indexes=[i for i, _ in stages],
                        layout=layout, n_steps=cfg.round_steps, step_s=cfg.step_s, rules=cfg.rules,
                        sends=[c.push for c in conns])
        for chef, c in enumerate(conns):
            c.game = game.sides[chef]
            c.push(json.dumps({"type": "round", "kind": "pair", "stage_index": stages[chef][0], "label": "Partner",
                               "layout": layout_message(game.layout), "agent_index": 1 - chef,
                               "human_index": chef, "n_steps": cfg.round_steps, "step_ms": cfg.step_ms,
                               "starts_in_ms": START_DELAY_S * 1000, "partner": True}))
            c.push(game.message())
        self.scheduler.add(game, START_DELAY_S)

    def _partner_left(self, side: PairSide) -> None:
        """``side``'s participant left (closed the page, lost the connection, opened another tab, was
        reset): an unfinished game ends for both, and the partner is told and re-queued or finished."""
        game = side.game
        if game.finished:
            return
        self.scheduler.cancel(game)
        other = side.other
        conn = next((c for c in self.conns.values() if c.game is other), None)
        if conn is None:
            return
        conn.game = None
        conn.push(json.dumps({"type": "partner_left", "message": PARTNER_LEFT[self.cfg.partner_left]}))
        self._after_partner_left(conn)

    def _after_partner_left(self, conn: Connection) -> None:
        if self.cfg.partner_left == "finish":
            self._spawn(self._end_session(conn, "partner_left"))
        else:
            self._enqueue(conn)

    async def _finish_pair(self, game: PairGame) -> None:
        st = self.store
        results = [game.result_for(i, self.cfg.min_key_presses) for i in (0, 1)]
        sides = list(zip(game.round_ids, game.participant_ids, game.stage_indexes, results, strict=True))
        try:
            new = await st.call(st.finish_pair, sides, game.take_rows())
        except Exception as exc:  # noqa: BLE001
            print(f"mesh study: could not store pair round {game.round_ids}: {exc}", file=sys.stderr)
            game.send('{"type":"error","message":"the round could not be saved; it will restart"}')
            return
        for side, stage in zip(game.sides, new, strict=True):
            side.send(json.dumps({"type": "done", "kind": "pair", "soups": int(game.soups), "stage_index": stage}))

    # -- researcher view ------------------------------------------------------------------------
    def _is_admin(self, request: Request) -> bool:
        auth = request.headers.get("authorization", "")
        token = auth[7:].strip() if auth.lower().startswith("bearer ") else request.query_params.get("token", "")
        return bool(token) and bool(self.admin_token) and hmac.compare_digest(
            token.encode("utf-8", "replace"), self.admin_token.encode())

    async def _progress(self) -> dict:
        prog = await self.store.call(self.store.progress)
        plans = prog.pop("_plans")
        completed = [plans[p["id"]] for p in prog["participants"] if p["completed"] and not p["withdrawn"]]
        held = [plans[p["id"]] for p in prog["participants"] if not p["slot_released"]]
        prog["balance"] = {"completed": balance_counts(self.cfg, completed), "held": balance_counts(self.cfg, held)}
        from mesh.study.design import block_size

        prog["block_size"] = block_size(self.cfg)
        return prog

    async def admin(self, request: Request) -> Response:
        if not self._is_admin(request):
            return PlainTextResponse("unauthorised", status_code=401, headers={"WWW-Authenticate": "Bearer"})
        prog = await self._progress()
        note = request.query_params.get("note", "")
        return HTMLResponse(admin_html(prog, self.scheduler, request.query_params.get("token", ""), note[:200]),
                            headers=SECURITY_HEADERS)

    async def admin_progress(self, request: Request) -> Response:
        if not self._is_admin(request):
            return _error(401, "unauthorised")
        return _json(await self._progress())

    async def admin_action(self, request: Request) -> Response:
        """POST /admin/unlock or /admin/reset with ``pid`` (form or JSON); redirects back to /admin for forms."""
        if not self._is_admin(request):
            return _error(401, "unauthorised")
        action = request.url.path.rsplit("/", 1)[-1]
        is_json = request.headers.get("content-type", "").startswith("application/json")
        data = await (_read_json(request) if is_json else _read_form(request))
        pid = data.get("pid")
        if not isinstance(pid, str) or not PID_RE.match(pid):
            raise BadRequest(400, "pid must be a participant id")
        st = self.store
        p = await st.call(st.participant, pid)
        ok = await st.call(st.unlock if action == "unlock" else st.reset, pid)
        if ok and p is not None and p["id"] in self.conns:  # a live game of that participant stops
            conn = self.conns[p["id"]]
            self._drop_game(conn)
            conn.push('{"type":"replaced"}')
            conn.push(None)
        if is_json:
            return _json({"ok": ok, "action": action, "pid": pid}, 200 if ok else 404)
        from urllib.parse import quote

        note = f"{action} {pid}: {'done' if ok else 'no such participant'}"
        token = request.query_params.get("token", "")
        return Response(status_code=303, headers={"Location": f"/admin?token={quote(token)}&note={quote(note)}"})

    async def admin_metrics(self, request: Request) -> Response:
        if not self._is_admin(request):
            return _error(401, "unauthorised")
        m = self.scheduler.metrics
        out = {**m.summary(), "live_games": len(self.scheduler.games), "connections": len(self.conns)}
        if request.query_params.get("reset") == "1":
            m.reset()
        return _json(out)

    async def admin_export(self, request: Request) -> Response:
        """The export, built by a separate process (pandas and the trial replay never hold this loop)."""
        if not self._is_admin(request):
            return _error(401, "unauthorised")
        import tempfile
        from pathlib import Path

        with tempfile.TemporaryDirectory(prefix="mesh-export-") as tmp:
            out = Path(tmp) / "export.zip"
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "mesh.study.export", self.db_url, str(out),
                stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE)
            _, err = await proc.communicate()
            if proc.returncode != 0 or not out.exists():
                msg = err.decode("utf-8", "replace").strip().splitlines()
                return _error(500, "the export failed: " + (msg[-1] if msg else f"exit {proc.returncode}"))
            data = await asyncio.get_running_loop().run_in_executor(None, out.read_bytes)
        return Response(data, media_type="application/zip",
                        headers={"Content-Disposition": 'attachment; filename="mesh-study-export.zip"'})

    # -- pages ----------------------------------------------------------------------------------
    async def index(self, request: Request) -> Response:
        body, ctype = self.static["index.html"]
        return Response(body, media_type=ctype, headers=SECURITY_HEADERS)

    async def static_file(self, request: Request) -> Response:
        entry = self.static.get(request.path_params.get("name", ""))
        if entry is None:
            return PlainTextResponse("not found", status_code=404)
        return Response(entry[0], media_type=entry[1], headers=SECURITY_HEADERS)

    async def healthz(self, request: Request) -> Response:
        return PlainTextResponse("ok")

    async def public_config(self, request: Request) -> Response:
        return _json({"title": self.cfg.title, "pid_params": list(self.cfg.pid_params)})


_WARM: dict[str, str] = {}

ENDED_NOTES = {
    "lobby_timeout": "No other participant became free to play with you in time, so the study ends here. "
                     "Thank you for waiting: your completion code is below.",
    "partner_left": "Your partner left the study, so it ends here for you. Your completion code is below.",
}
PARTNER_LEFT = {
    "requeue": "Your partner left, so this round has ended. You are waiting for a new partner; the round "
               "will be played again from the beginning.",
    "finish": "Your partner left, so this round has ended, and the study ends here for you.",
}


def pair_layout(plan: list[dict], stage: dict, played_first: set[str], played_second: set[str]) -> str:
    """The layout a new pair plays: in the order of the first waiter's plan (from their current
    stage on, then the earlier ones), the first that neither has played, else the first the first
    waiter has not played, else their current stage's. Partners who stay together so play every
    pair layout once, whoever of them waits first each time."""
    order = [s["layout"] for s in plan if s["kind"] == "pair"]
    k = int(stage.get("pair_index", 0))
    order = order[k:] + order[:k]
    for lay in order:
        if lay not in played_first and lay not in played_second:
            return lay
    for lay in order:
        if lay not in played_first:
            return lay
    return stage["layout"]


def layout_texts(cfg: StudyConfig) -> dict[str, str]:
    """The text of every layout the config names (shipped names and .layout paths)."""
    from mesh.env.layout import layout_source

    return {name: layout_source(name) for name in {*cfg.layouts, *cfg.pair_layout_list, cfg.tutorial_layout}}


def agent_hash(agent, layout: str) -> str:  # noqa: ANN001
    """A fingerprint of the trained artefacts an agent was built from ("builtin" for scripted agents).

    Library agents (``mesh``, ``baseline``, ...) read their layout's artefact folder; its files' names
    and bytes are hashed (SHA-256, first 16 hex digits).
    """
    import hashlib

    if type(agent).__module__ in ("mesh.env.agent", "mesh.agents.scripted"):
        return "builtin"
    from mesh.policies import artifacts

    folder = artifacts.artifact_dir("train", layout)
    if not folder.is_dir():
        return "unknown"
    h = hashlib.sha256()
    for f in sorted(folder.rglob("*")):
        if f.is_file():
            h.update(f.relative_to(folder).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def warm_up(cfg: StudyConfig) -> None:
    """Compile the engine and features and build every configured agent once, before serving.

    A missing model (say, an agent whose weights were not trained for a layout) fails here, with
    the agent's one-sentence error, rather than in a participant's round. Records each agent's
    artefact hash per layout.
    """
    import numpy as np

    from mesh.agents import make_agent
    from mesh.env.features import featurize

    for layout in cfg.pair_layout_list if cfg.has_pair_rounds else ():
        eng = engine_for(layout, cfg.rules)  # compiled here, not in a pair's first tick
        state = eng.reset(1)
        for a in range(6):
            eng.step(state, np.full((1, 2), a, np.int64), check=False)
    for layout in {*(cfg.layouts if cfg.has_agent_rounds else ()), cfg.tutorial_layout}:
        eng = engine_for(layout, cfg.rules)
        agents = cfg.agents if cfg.has_agent_rounds else ()
        for name in {*agents, cfg.tutorial_agent} if cfg.tutorial or agents else ():
            for ai in ([0, 1] if cfg.counterbalance_agent_index else [cfg.agent_index]):
                agent = make_agent(name, eng.layout, seed=0)
                agent.reset(eng.layout, ai)
                state = eng.reset(1)
                for _ in range(3):
                    a = int(agent.act(state, featurize(eng.layout, state))[0])
                    joint = np.full((1, 2), 4, np.int64)
                    joint[0, ai] = a
                    res = eng.step(state, joint)
                    agent.observe(joint, res)
                    agent.beliefs()
            _WARM[f"{name}@{layout}"] = agent_hash(agent, layout)


def _hash(token: str) -> str:
    from mesh.study.db import hash_token

    return hash_token(token)


def _validate_answer(cfg: StudyConfig, stage: dict, kind: str, answer: dict) -> dict:
    if kind != stage["kind"]:
        raise BadRequest(409, f"this stage is a {stage['kind']}, not a {kind}")
    if kind == "consent":
        if answer.get("agree") is not True:
            raise BadRequest(400, "consent needs agree: true")
        return {"agree": True}
    if kind == "instructions":
        return {"ok": True}
    if kind == "demographics":
        age, gender = answer.get("age"), answer.get("gender")
        if not isinstance(age, int) or isinstance(age, bool) or not cfg.min_age <= age <= cfg.max_age:
            raise BadRequest(400, f"age must be a whole number from {cfg.min_age} to {cfg.max_age}")
        if gender not in cfg.gender_options:
            raise BadRequest(400, f"gender must be one of {list(cfg.gender_options)}")
        return {"age": age, "gender": gender}
    if kind == "check":
        keys, width, height, touch = answer.get("keys"), answer.get("width"), answer.get("height"), answer.get("touch")
        if not isinstance(keys, list) or not set(ARROWS) <= {k for k in keys if isinstance(k, str)}:
            raise BadRequest(400, "the keyboard check needs all four arrow keys pressed")
        if (not isinstance(width, int) or isinstance(width, bool) or not isinstance(height, int)
                or isinstance(height, bool) or width < cfg.min_screen_width or not isinstance(touch, bool)):
            raise BadRequest(400, f"the window must be at least {cfg.min_screen_width} pixels wide")
        ua = answer.get("ua", "")
        return {"keys": sorted(set(ARROWS)), "width": width, "height": height, "touch": touch,
                "ua": ua[:300] if isinstance(ua, str) else ""}
    if kind == "likert":
        q = answer.get("q")
        if (not isinstance(q, list) or len(q) != 4
                or not all(isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 5 for v in q)):
            raise BadRequest(400, "likert answers are four integers 1 to 5")
        return {"q": q, "layout": stage["layout"], "agent": stage["agent"], "round_index": stage["round_index"],
                "label": stage["label"]}
    if kind == "preference":
        label = answer.get("choice")
        by_label = {o["label"]: o["agent"] for o in stage["options"]}
        if label not in by_label:
            raise BadRequest(400, f"choice must be one of {sorted(by_label)}")
        return {"choice": by_label[label], "label": label, "layout": stage["layout"]}
    raise BadRequest(409, f"a {kind} stage takes no submission")


def create_app(cfg: StudyConfig, db_url: str, quiet: bool = False) -> Starlette:
    """The ASGI app for ``cfg``, storing into ``db_url``."""
    sa = StudyApp(cfg, db_url, quiet=quiet)

    def wrap(handler):
        async def endpoint(request: Request) -> Response:
            try:
                return await handler(request)
            except BadRequest as exc:
                return _error(exc.status, exc.message)
        return endpoint

    routes = [
        Route("/", sa.index), Route("/healthz", sa.healthz), Route("/static/{name}", sa.static_file),
        Route("/api/config", sa.public_config),
        Route("/api/session", wrap(sa.session), methods=["POST"]),
        Route("/api/state", wrap(sa.state)),
        Route("/api/submit", wrap(sa.submit), methods=["POST"]),
        Route("/admin", sa.admin), Route("/admin/progress.json", sa.admin_progress),
        Route("/admin/metrics", sa.admin_metrics), Route("/admin/export.zip", sa.admin_export),
        Route("/admin/unlock", wrap(sa.admin_action), methods=["POST"]),
        Route("/admin/reset", wrap(sa.admin_action), methods=["POST"]),
        WebSocketRoute("/ws", sa.websocket),
    ]
    app = Starlette(routes=routes, lifespan=sa.lifespan)
    app.state.study = sa
    return app


def serve(cfg: StudyConfig, db_url: str, host: str = "127.0.0.1", port: int = 8000, quiet: bool = False) -> None:
    """Run the server until interrupted."""
    import uvicorn

    sys.setswitchinterval(0.0005)  # hand the GIL back to the game loop quickly after DB work
    # Agents run tiny matrix products each step: one BLAS thread for the whole server process
    # (a multi-threaded BLAS is 10-100x slower for them on a busy machine; see mesh.threads).
    from mesh.threads import single_blas_thread

    single_blas_thread().__enter__()
    warm_up(cfg)
    app = create_app(cfg, db_url, quiet=quiet)
    uvicorn.run(app, host=host, port=port, log_level="warning", ws_max_size=MAX_WS_TEXT * 2,
                ws_ping_interval=20.0, ws_ping_timeout=20.0, limit_concurrency=2000, timeout_keep_alive=10,
                access_log=False, server_header=False)


def main(argv: list[str] | None = None) -> None:
    """``python -m mesh.study.server --config FILE --db URL --port N``: what the test harnesses run."""
    import argparse

    from mesh.study.config import load_config

    ap = argparse.ArgumentParser(prog="mesh-study-server")
    ap.add_argument("--config")
    ap.add_argument("--db", default="sqlite:///study.db")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=8000)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    from mesh.errors import MeshError

    try:
        serve(load_config(args.config), args.db, args.host, args.port, quiet=args.quiet)
    except MeshError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
