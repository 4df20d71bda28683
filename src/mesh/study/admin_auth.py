"""The researcher's login: a form that takes the admin token once and sets a session cookie
(HttpOnly, SameSite=Strict, path /admin), CSRF tokens for the page's POST forms, a throttle on
failed logins, and the rule that refuses a weak admin token at start. No token ever travels in a URL.

Scripts may still send ``Authorization: Bearer <token>`` (not ambient, so no CSRF check applies).
"""

from __future__ import annotations

import hmac
import secrets
import time

from mesh.study.errors import StudyConfigError

COOKIE = "mesh_admin"
MIN_TOKEN_LENGTH = 16
MIN_DISTINCT = 8


def check_admin_token(token: str) -> None:
    """Raise :class:`StudyConfigError` for a weak admin token (empty is fine: a random one is made)."""
    if not token:
        return
    if len(token) < MIN_TOKEN_LENGTH or len(set(token)) < MIN_DISTINCT:
        raise StudyConfigError(
            f"the admin token is too weak: use at least {MIN_TOKEN_LENGTH} characters with at least "
            f"{MIN_DISTINCT} different ones (e.g. python -c 'import secrets; print(secrets.token_urlsafe(24))').")


class AdminSessions:
    """Logged-in researcher sessions (in memory: a restart logs out), and the failed-login throttle:
    after ``max_failures`` failures of one client within ``window_s`` its logins are refused until
    the window has passed."""

    def __init__(self, admin_token: str, ttl_s: float = 8 * 3600.0, max_failures: int = 5,
                 window_s: float = 900.0):
        self.admin_token = admin_token
        self.ttl_s = ttl_s
        self.max_failures = max_failures
        self.window_s = window_s
        self.sessions: dict[str, tuple[float, str]] = {}  # session id -> (expires, CSRF token)
        self.failures: dict[str, list[float]] = {}  # client -> times of its recent failed logins

    def token_ok(self, candidate: str) -> bool:
        admin = self.admin_token
        return bool(candidate) and bool(admin) and hmac.compare_digest(
            candidate.encode("utf-8", "replace"), admin.encode("utf-8"))

    def throttled(self, client: str) -> bool:
        now = time.monotonic()
        recent = [t for t in self.failures.get(client, []) if now - t < self.window_s]
        self.failures[client] = recent
        if not recent:
            self.failures.pop(client, None)
        return len(recent) >= self.max_failures

    def failed(self, client: str) -> None:
        self.failures.setdefault(client, []).append(time.monotonic())
        if len(self.failures) > 10_000:  # bounded: forget the oldest clients
            self.failures.pop(next(iter(self.failures)))

    def login(self) -> tuple[str, str]:
        """A new session: (session id for the cookie, its CSRF token)."""
        now = time.monotonic()
        self.sessions = {k: v for k, v in self.sessions.items() if v[0] > now}
        sid, csrf = secrets.token_urlsafe(32), secrets.token_urlsafe(24)
        self.sessions[sid] = (now + self.ttl_s, csrf)
        return sid, csrf

    def csrf_of(self, sid: str) -> str | None:
        """The CSRF token of a live session ``sid`` (None: no such session)."""
        entry = self.sessions.get(sid or "")
        if entry is None or entry[0] <= time.monotonic():
            self.sessions.pop(sid or "", None)
            return None
        return entry[1]

    def logout(self, sid: str) -> None:
        self.sessions.pop(sid or "", None)


def cookie_header(sid: str, secure: bool, max_age: int | None = None) -> str:
    """The Set-Cookie value of the admin session (an empty ``sid`` with max_age 0 clears it)."""
    parts = [f"{COOKIE}={sid}", "Path=/admin", "HttpOnly", "SameSite=Strict"]
    if max_age is not None:
        parts.append(f"Max-Age={max_age}")
    if secure:
        parts.append("Secure")
    return "; ".join(parts)
