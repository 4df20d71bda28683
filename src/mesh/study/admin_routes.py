"""The researcher's routes: ``/admin`` (the login form, then the progress page), ``POST /admin/login``
and ``/admin/logout``, ``/admin/progress.json``, ``/admin/metrics``, ``/admin/export.zip`` and ``POST
/admin/unlock`` and ``/admin/reset``. A researcher logs in once with the admin token (a session cookie,
:mod:`mesh.study.admin_auth`); scripts send ``Authorization: Bearer``. The token is never read from a URL."""

from __future__ import annotations

import asyncio
import hmac
import tempfile
from pathlib import Path
from urllib.parse import quote

from starlette.requests import Request
from starlette.responses import HTMLResponse, Response

from mesh.study.admin import admin_html, balance_mark, login_html
from mesh.study.admin_auth import COOKIE, cookie_header
from mesh.study.design import balance_counts, block_size
from mesh.study.game_socket import GameSocket
from mesh.study.priority import background_command
from mesh.study.state import StudyState
from mesh.study.web import (
    PID_RE,
    BadRequest,
    bearer_token,
    error_response,
    json_response,
    read_form,
    read_json,
)


def _client(request: Request) -> str:
    return request.client.host if request.client else ""


class AdminRoutes:
    """The researcher view's handlers; ``socket`` stops the live game of a participant unlocked or reset."""

    def __init__(self, study: StudyState, socket: GameSocket):
        self.study = study
        self.socket = socket

    def is_admin(self, request: Request) -> bool:
        """A live login session (the cookie) or the admin token as a bearer token (throttled like logins)."""
        auth = self.study.admin_sessions
        if auth.csrf_of(request.cookies.get(COOKIE, "")) is not None:
            return True
        token = bearer_token(request)
        if not token:
            return False
        client = _client(request)
        if auth.throttled(client):
            return False
        if auth.token_ok(token):
            return True
        auth.failed(client)
        return False

    async def login(self, request: Request) -> Response:
        """POST /admin/login with the form's ``token``: a session cookie and back to /admin."""
        auth, client = self.study.admin_sessions, _client(request)
        if auth.throttled(client):
            return HTMLResponse(login_html("Too many failed logins from here; please wait 15 minutes."),
                                status_code=429)
        data = await read_form(request)
        if not auth.token_ok(data.get("token", "")):
            auth.failed(client)
            await asyncio.sleep(0.5)  # a wrong guess costs time (the loop keeps running)
            return HTMLResponse(login_html("That is not the admin token."), status_code=401)
        sid, _ = auth.login()
        return Response(status_code=303, headers={
            "Location": "/admin", "Set-Cookie": cookie_header(sid, request.url.scheme == "https")})

    async def logout(self, request: Request) -> Response:
        sid = request.cookies.get(COOKIE, "")
        data = await read_form(request)
        csrf = self.study.admin_sessions.csrf_of(sid)
        if csrf is not None and hmac.compare_digest(csrf, data.get("csrf", "")):
            self.study.admin_sessions.logout(sid)
        return Response(status_code=303, headers={
            "Location": "/admin", "Set-Cookie": cookie_header("", request.url.scheme == "https", max_age=0)})

    async def _progress(self) -> dict:
        cfg, st = self.study.cfg, self.study.store
        prog = await st.call(st.progress)
        plans = prog.pop("_plans")
        completed = [plans[p["id"]] for p in prog["participants"] if p["completed"] and not p["withdrawn"]]
        held = [plans[p["id"]] for p in prog["participants"] if not p["slot_released"]]
        prog["balance"] = {"completed": balance_counts(cfg, completed), "held": balance_counts(cfg, held)}
        prog["balance_n"] = {"completed": len(completed), "held": len(held)}
        for name, cells in prog["balance"].items():
            n = prog["balance_n"][name]
            prog.setdefault("balance_marks", {})[name] = {fam: balance_mark(c, n) for fam, c in cells.items()}
        prog["block_size"] = block_size(cfg)
        return prog

    async def admin(self, request: Request) -> Response:
        csrf = self.study.admin_sessions.csrf_of(request.cookies.get(COOKIE, ""))
        if csrf is None:
            return HTMLResponse(login_html())
        prog = await self._progress()
        note = request.query_params.get("note", "")
        return HTMLResponse(admin_html(prog, self.study.scheduler, csrf, note[:200]))

    async def progress(self, request: Request) -> Response:
        if not self.is_admin(request):
            return error_response(401, "unauthorised")
        return json_response(await self._progress())

    async def action(self, request: Request) -> Response:
        """POST /admin/unlock or /admin/reset with ``pid`` (form or JSON); redirects back to /admin for forms."""
        if not self.is_admin(request):
            return error_response(401, "unauthorised")
        action = request.url.path.rsplit("/", 1)[-1]
        is_json = request.headers.get("content-type", "").startswith("application/json")
        data = await (read_json(request) if is_json else read_form(request))
        csrf = self.study.admin_sessions.csrf_of(request.cookies.get(COOKIE, ""))
        if not bearer_token(request) and not (csrf and hmac.compare_digest(csrf, str(data.get("csrf", "")))):
            raise BadRequest(403, "this form has expired; please reload the admin page")  # a cross-site post
        pid = data.get("pid")
        if not isinstance(pid, str) or not PID_RE.match(pid):
            raise BadRequest(400, "pid must be a participant id")
        st = self.study.store
        p = await st.call(st.participant, pid)
        ok = await st.call(st.unlock if action == "unlock" else st.reset, pid)
        if ok and p is not None and p["id"] in self.study.conns:  # a live game of that participant stops
            conn = self.study.conns[p["id"]]
            self.socket.drop_game(conn)
            conn.push('{"type":"replaced"}')
            conn.push(None)
        if is_json:
            return json_response({"ok": ok, "action": action, "pid": pid}, 200 if ok else 404)
        note = f"{action} {pid}: {'done' if ok else 'no such participant'}"
        return Response(status_code=303, headers={"Location": f"/admin?note={quote(note)}"})

    async def metrics(self, request: Request) -> Response:
        if not self.is_admin(request):
            return error_response(401, "unauthorised")
        sched = self.study.scheduler
        out = {**sched.metrics.summary(), "live_games": len(sched.games), "connections": len(self.study.conns)}
        if request.query_params.get("reset") == "1":
            sched.metrics.reset()
        return json_response(out)

    async def export(self, request: Request) -> Response:
        """The export, built by a separate process (pandas and the trial replay never hold this loop)."""
        if not self.is_admin(request):
            return error_response(401, "unauthorised")
        with tempfile.TemporaryDirectory(prefix="mesh-export-") as tmp:
            out = Path(tmp) / "export.zip"
            # at background priority (mesh.study.priority): the export gives way to the games' ticks
            proc = await asyncio.create_subprocess_exec(
                *background_command("mesh.study.export", self.study.db_url, str(out)),
                stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE)
            _, err = await proc.communicate()
            if proc.returncode != 0 or not out.exists():
                msg = err.decode("utf-8", "replace").strip().splitlines()
                return error_response(500, "the export failed: " + (msg[-1] if msg else f"exit {proc.returncode}"))
            data = await asyncio.get_running_loop().run_in_executor(None, out.read_bytes)
        return Response(data, media_type="application/zip",
                        headers={"Content-Disposition": 'attachment; filename="mesh-study-export.zip"'})
