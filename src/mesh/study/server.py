"""The study server: a Starlette ASGI app (HTTP API, researcher view, WebSocket game) on uvicorn.

Routes: ``/`` the participant page, ``/static/<file>`` its assets (served from memory, loaded once
from the package, plus the kitchen's sprite sheet of :func:`mesh.env.sprites.atlas`: no
request path reaches the file system), ``/healthz``, ``/api/session``, ``/api/state``,
``/api/submit`` (:mod:`mesh.study.participant_routes`), ``/ws`` (the game,
:mod:`mesh.study.game_socket`, pairs through :mod:`mesh.study.lobby`), ``/admin`` (+
``/admin/progress.json``, ``/admin/metrics``, ``/admin/export.zip``, ``POST /admin/unlock`` and
``/admin/reset``, :mod:`mesh.study.admin_routes`), which need a researcher login (``/admin/login``, a
session cookie) or the admin token as a bearer token. Every HTTP response carries the security
headers (no-store, nosniff, CSP, ...). The handlers share
one :class:`mesh.study.state.StudyState`.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import Response
from starlette.routing import Route, WebSocketRoute

from mesh.study.admin_routes import AdminRoutes
from mesh.study.config import StudyConfig
from mesh.study.game_socket import GameSocket
from mesh.study.lobby import Lobby
from mesh.study.participant_routes import ParticipantRoutes
from mesh.study.state import StudyState
from mesh.study.warmup import warm_up  # noqa: F401  the server's warm-up, mesh.study.serving calls it here
from mesh.study.web import BadRequest, SecurityHeaders, error_response


def _refusing(handler: Callable[[Request], Awaitable[Response]]) -> Callable[[Request], Awaitable[Response]]:
    """``handler`` with a :class:`BadRequest` answered as its status and one-sentence JSON error."""
    async def endpoint(request: Request) -> Response:
        try:
            return await handler(request)
        except BadRequest as exc:
            return error_response(exc.status, exc.message, exc.retry)
    return endpoint


def create_app(cfg: StudyConfig, db_url: str, quiet: bool = False) -> Starlette:
    """The ASGI app for ``cfg``, storing into ``db_url``."""
    study = StudyState(cfg, db_url, quiet=quiet)
    lobby = Lobby(study)
    socket = GameSocket(study, lobby)
    part = ParticipantRoutes(study)
    admin = AdminRoutes(study, socket)
    routes = [
        Route("/", part.index), Route("/healthz", part.healthz), Route("/static/{name}", part.static_file),
        Route("/api/config", part.public_config),
        Route("/api/session", _refusing(part.session), methods=["POST"]),
        Route("/api/state", _refusing(part.state)),
        Route("/api/submit", _refusing(part.submit), methods=["POST"]),
        Route("/admin", admin.admin), Route("/admin/progress.json", admin.progress),
        Route("/admin/login", _refusing(admin.login), methods=["POST"]),
        Route("/admin/logout", _refusing(admin.logout), methods=["POST"]),
        Route("/admin/metrics", admin.metrics), Route("/admin/export.zip", admin.export),
        Route("/admin/unlock", _refusing(admin.action), methods=["POST"]),
        Route("/admin/reset", _refusing(admin.action), methods=["POST"]),
        WebSocketRoute("/ws", socket.websocket),
    ]
    app = Starlette(routes=routes, lifespan=lambda _app: study.lifespan(socket.on_finish),
                    middleware=[Middleware(SecurityHeaders)])
    app.state.study = study
    return app
