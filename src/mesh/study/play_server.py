"""The ``mesh play`` page: a Starlette app on 127.0.0.1 where a person picks a layout and an agent (or two
agents to watch), plays with the keyboard and sees the score and, if asked, the agent's belief live.

Routes: ``/`` the page (``static/play.html``, drawn by the study's ``game.js`` and ``style.css``),
``/static/<file>`` (the study's files, from memory), ``/api/choices`` (layouts, agents, partners) and
``/ws`` (the round). The app answers at once: the game's libraries (torch, the agents) load in a
thread once it listens (``load_rounds``, which returns a :class:`mesh.study.play.PlayRounds`), and a
Start waits for them. WebSocket messages: ``start`` (``layout``, ``agent``, ``partner``: ``"you"`` or an
agent, ``agent_index``, ``belief``), the study's ``key``/``down``/``up`` and ``stop``; the server sends
``loading``, ``round``, the study's ``s`` frames (with ``belief`` when shown), ``done`` and ``error``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from mesh.study.connection import Connection
from mesh.study.protocol import layout_message
from mesh.study.web import SECURITY_HEADERS, SecurityHeaders, json_response, static_files

HUMAN = "you"
START_DELAY_S = 0.5
KEY_NAMES = {"ArrowUp", "ArrowDown", "ArrowRight", "ArrowLeft", " "}  # what game.js sends
MAX_TEXT = 2048  # the longest message read (the study's bound)
MAX_PER_S = 100  # messages read per second; more are dropped


@dataclass(frozen=True)
class PlayChoices:
    """What the page offers: layouts, agents, partners (``you`` and agents), their belief names, the round."""

    layouts: tuple[str, ...]
    agents: tuple[str, ...]
    partners: tuple[str, ...]
    seconds: float = 60.0
    step_ms: float = 150.0
    belief_names: Callable[[str, str], list[str] | None] = lambda agent, layout: None  # (agent, layout) -> names

    def public(self) -> dict:
        return {"layouts": list(self.layouts), "agents": list(self.agents), "partners": [HUMAN, *self.partners],
                "seconds": self.seconds, "step_ms": self.step_ms}


class _Budget:
    """At most ``per_s`` messages in every second of the wall clock."""

    def __init__(self, per_s: int):
        self.per_s, self.window, self.count = per_s, 0.0, 0

    def take(self) -> bool:
        now = time.monotonic()
        if now - self.window >= 1.0:
            self.window, self.count = now, 0
        self.count += 1
        return self.count <= self.per_s


def _error(message: str) -> str:
    return json.dumps({"type": "error", "message": message})


class PlaySocket:
    """``/ws``: one browser's rounds."""

    def __init__(self, choices: PlayChoices):
        self.choices = choices
        self.rounds: asyncio.Future  # the loading PlayRounds, set when the app starts

    async def websocket(self, ws: WebSocket) -> None:
        origin = ws.headers.get("origin")
        if origin and urlsplit(origin).netloc != ws.headers.get("host"):  # only this page may play
            await ws.close(code=1008)
            return
        await ws.accept()
        conn = Connection(ws, 0)
        conn.sender = asyncio.create_task(conn.send_loop())
        limiter = _Budget(MAX_PER_S)
        try:
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    break
                await self._handle(conn, msg.get("text"), limiter)
        except (WebSocketDisconnect, RuntimeError):
            pass
        finally:
            if conn.game is not None and self.rounds.done():
                self.rounds.result().stop(conn.game)
            conn.closed = True
            conn.sender.cancel()
            with contextlib.suppress(Exception):
                await ws.close()

    async def _handle(self, conn: Connection, text: str | None, limiter: _Budget) -> None:
        if not isinstance(text, str) or len(text) > MAX_TEXT or not limiter.take():
            return
        try:
            msg = json.loads(text)
        except (ValueError, RecursionError):
            return
        if not isinstance(msg, dict):
            return
        kind, game = msg.get("type"), conn.game
        if kind in ("key", "down", "up"):
            a, key, ts = msg.get("a"), msg.get("k", "bot"), msg.get("ts", 0)
            ok = isinstance(a, int) and not isinstance(a, bool) and 0 <= a <= 5 and key in KEY_NAMES
            if ok and isinstance(ts, int | float) and game is not None and not game.finished:
                if kind == "up":
                    game.release(a, key, float(ts))
                else:
                    game.key(a, key, float(ts), hold=kind == "down")
        elif kind == "start":
            await self._start(conn, msg)
        elif kind == "stop" and game is not None and self.rounds.done():
            self.rounds.result().stop(game)

    def _refusal(self, msg: dict) -> str | None:
        c = self.choices
        if msg.get("layout") not in c.layouts:
            return "Choose one of the layouts offered."
        if msg.get("agent") not in c.agents:
            return "Choose one of the agents offered."
        if msg.get("partner", HUMAN) not in (HUMAN, *c.partners):
            return "Choose one of the partners offered."
        if msg.get("agent_index", 0) not in (0, 1):
            return "The agent's chef is chef 0 or chef 1."
        return None

    async def _start(self, conn: Connection, msg: dict) -> None:
        refusal = self._refusal(msg)
        if refusal:
            conn.push(_error(refusal))
            return
        if conn.game is not None and self.rounds.done():
            self.rounds.result().stop(conn.game)
            conn.game = None
        if not self.rounds.done():
            conn.push('{"type":"loading"}')
        try:
            rounds = await asyncio.shield(self.rounds)
            partner = msg.get("partner", HUMAN)
            game = await asyncio.to_thread(rounds.open, msg["layout"], msg["agent"], int(msg.get("agent_index", 0)),
                                           None if partner == HUMAN else partner, bool(msg.get("belief")), conn.push)
        except Exception as exc:  # noqa: BLE001 - the page says what went wrong and stays usable
            conn.push(_error(f"The round could not start: {exc}"))
            return
        if conn.closed:
            return
        conn.game = game
        names = self.choices.belief_names(msg["agent"], msg["layout"]) if game.show_belief else None
        k = None if game.belief is None else len(game.belief[0])
        hello = {"type": "round", "layout": layout_message(game.layout), "agent": msg["agent"],
                 "partner": msg.get("partner", HUMAN), "agent_index": game.agent_index,
                 "human_index": -1 if game.partner is not None else game.human_index, "n_steps": game.n_steps,
                 "step_ms": self.choices.step_ms, "starts_in_ms": START_DELAY_S * 1000,
                 "belief_names": None if k is None else
                 [names[j] if names and j < len(names) else f"strategy {j}" for j in range(k)]}
        conn.push(json.dumps(hello))
        conn.push(game.message())
        rounds.begin(game, START_DELAY_S)


def create_play_app(choices: PlayChoices, load_rounds: Callable[[], Any]) -> Starlette:
    """The ``mesh play`` app; ``load_rounds()`` (run in a thread once the app starts) returns the
    :class:`mesh.study.play.PlayRounds` that plays the rounds."""
    files = static_files()
    socket = PlaySocket(choices)

    async def page(_request: Request) -> Response:
        body, kind = files["play.html"]
        return Response(body, media_type=kind, headers=SECURITY_HEADERS)

    async def static(request: Request) -> Response:
        entry = files.get(request.path_params["name"])
        if entry is None:
            return Response("not found", status_code=404, headers=SECURITY_HEADERS)
        return Response(entry[0], media_type=entry[1], headers=SECURITY_HEADERS)

    async def api_choices(_request: Request) -> Response:
        return json_response({**choices.public(), "ready": socket.rounds.done()})

    @contextlib.asynccontextmanager
    async def lifespan(_app):  # noqa: ANN001, ANN202
        async def load() -> Any:
            rounds = await asyncio.to_thread(load_rounds)
            rounds.start_ticking()
            return rounds

        task = asyncio.ensure_future(load())
        socket.rounds = task
        yield
        if task.done() and not task.cancelled() and task.exception() is None:
            task.result().scheduler.stop()
        else:
            task.cancel()

    routes = [Route("/", page), Route("/static/{name}", static), Route("/api/choices", api_choices),
              WebSocketRoute("/ws", socket.websocket)]
    return Starlette(routes=routes, lifespan=lifespan, middleware=[Middleware(SecurityHeaders)])


__all__ = ["PlayChoices", "create_play_app", "HUMAN"]
