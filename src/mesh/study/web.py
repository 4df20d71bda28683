"""HTTP helpers of the study server: JSON replies with the security headers, bounded request
bodies, the participant page's files served from memory, and the new-session rate limit."""

from __future__ import annotations

import json
import re
import time
from collections import OrderedDict
from importlib import resources
from typing import Any
from urllib.parse import parse_qs

from starlette.requests import Request
from starlette.responses import JSONResponse

from mesh.env.render import sprite_atlas_png
from mesh.env.sprites import atlas

PID_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")
MAX_BODY = 16 * 1024
CONTENT_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
                 ".css": "text/css; charset=utf-8", ".svg": "image/svg+xml", ".png": "image/png"}
SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff", "X-Frame-Options": "DENY", "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
    "Content-Security-Policy": "default-src 'self'; connect-src 'self' ws: wss:; img-src 'self' data:; "
                               "style-src 'self'; script-src 'self'; frame-ancestors 'none'; form-action 'self'",
}


class BadRequest(Exception):
    """A request the server refuses: ``status``, a one-sentence ``message`` for the client and whether
    trying again can help (``retry``: the participant's page offers "Try again" only then)."""

    def __init__(self, status: int, message: str, retry: bool = True):
        super().__init__(message)
        self.status = status
        self.message = message
        self.retry = retry


def static_files() -> dict[str, tuple[bytes, str]]:
    """The page's files from the package, and the sprite atlas of ``mesh data show``'s art."""
    files: dict[str, tuple[bytes, str]] = {}
    folder = resources.files("mesh.study") / "static"
    for entry in folder.iterdir():
        suffix = "." + entry.name.rsplit(".", 1)[-1] if "." in entry.name else ""
        if entry.is_file() and suffix in CONTENT_TYPES and entry.name != "study.toml":
            files[entry.name] = (entry.read_bytes(), CONTENT_TYPES[suffix])
    files["sprites.png"] = (sprite_atlas_png(), "image/png")
    files["sprites.json"] = (json.dumps(atlas()[1]).encode(), "application/json")
    return files


def json_response(data: Any, status: int = 200) -> JSONResponse:
    return JSONResponse(data, status_code=status, headers=SECURITY_HEADERS)


def error_response(status: int, message: str, retry: bool = True) -> JSONResponse:
    """``{"error": message, "retry": retry}`` with ``status``."""
    return json_response({"error": message, "retry": retry}, status)


def bearer_token(request: Request) -> str:
    """The ``Authorization: Bearer`` token ("" without one; a token is never read from the URL)."""
    auth = request.headers.get("authorization", "")
    return auth[7:].strip() if auth.lower().startswith("bearer ") else ""


async def read_body(request: Request) -> bytes:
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


async def read_json(request: Request) -> dict:
    body = await read_body(request)
    try:
        data = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise BadRequest(400, "the body must be a JSON object") from None
    if not isinstance(data, dict):
        raise BadRequest(400, "the body must be a JSON object")
    return data


async def read_form(request: Request) -> dict[str, str]:
    """A small urlencoded form (the researcher view's buttons), parsed with the standard library."""
    body = await read_body(request)
    try:
        return {k: v[0] for k, v in parse_qs(body.decode("utf-8"), max_num_fields=10).items()}
    except (UnicodeDecodeError, ValueError):
        raise BadRequest(400, "the body must be a form") from None


class TokenBucket:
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


class ClientBuckets:
    """A :class:`TokenBucket` per client (an IP address), for at most ``max_clients`` clients at once
    (the least recently seen are forgotten first)."""

    def __init__(self, per_minute: int, max_clients: int = 10_000):
        self.per_minute = per_minute
        self.max_clients = max_clients
        self.buckets: OrderedDict[str, TokenBucket] = OrderedDict()

    def take(self, client: str) -> bool:
        bucket = self.buckets.pop(client, None) or TokenBucket(self.per_minute)
        self.buckets[client] = bucket
        while len(self.buckets) > self.max_clients:
            self.buckets.popitem(last=False)
        return bucket.take()


class SecurityHeaders:
    """ASGI middleware: every HTTP response gets the :data:`SECURITY_HEADERS` it does not set itself
    (the export, errors and Starlette's own 404/405 answers included)."""

    def __init__(self, app):  # noqa: ANN001
        self.app = app
        self.extra = [(k.lower().encode(), v.encode()) for k, v in SECURITY_HEADERS.items()]

    async def __call__(self, scope, receive, send):  # noqa: ANN001
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def send_with_headers(message):  # noqa: ANN001
            if message["type"] == "http.response.start":
                have = {k.lower() for k, _ in message.get("headers", [])}
                message = {**message, "headers": [*message.get("headers", []),
                                                  *((k, v) for k, v in self.extra if k not in have)]}
            await send(message)

        return await self.app(scope, receive, send_with_headers)
