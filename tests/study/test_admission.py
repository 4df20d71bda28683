"""Who may start: required ids, the allow-list, the participant cap, the new-session rate limit,
and the researcher's unlock and reset; a second connection of one participant replaces the first."""

from __future__ import annotations

import asyncio
import json
import re

import httpx
import websockets
from study_helpers import ADMIN


def _session(base: str, **body) -> httpx.Response:
    return httpx.post(base + "/api/session", json=body)


def _consent(base: str, token: str, client: httpx.Client | None = None) -> httpx.Response:
    return (client or httpx).post(base + "/api/submit", json={"stage_index": 0, "kind": "consent",
                                                              "answer": {"agree": True}},
                                  headers={"Authorization": "Bearer " + token})


def test_admission_unlock_reset_and_second_connection(make_server):
    srv = make_server(require_pid=True, pid_format="any", allow_list=[f"a{i}" for i in range(1, 7)],
                      max_participants=2, new_sessions_per_minute=4)
    base = srv.base
    r = _session(base)
    assert r.status_code == 400 and "link on the recruiting platform" in r.json()["error"]
    r = _session(base, pid="stranger")
    assert r.status_code == 403 and "invited" in r.json()["error"]
    a1 = _session(base, pid="a1", study_id="S1", session_id="X1").json()
    a2 = _session(base, pid="a2").json()
    for a in (a1, a2):  # the cap counts participants past consent
        _consent(base, a["token"])
    r = _session(base, pid="a3")
    assert r.status_code == 503 and "full" in r.json()["error"]  # the cap: two participants
    # The same id in another browser (no token) gets a clear sentence, not a session.
    r = _session(base, pid="a1")
    assert r.status_code == 403 and "another browser" in r.json()["error"]

    admin = {"Authorization": f"Bearer {ADMIN}"}
    assert httpx.post(base + "/admin/unlock", json={"pid": "a1"}).status_code == 401
    assert httpx.post(base + "/admin/unlock", json={"pid": "a1"}, headers=admin).json()["ok"]
    moved = _session(base, pid="a1").json()  # the researcher unlocked it: this browser takes over
    assert moved["token"] != a1["token"] and moved["stage_index"] == 1
    assert httpx.get(base + "/api/state", headers={"Authorization": "Bearer " + a1["token"]}).status_code == 401
    # Reset (a form post from the logged-in admin page, with its CSRF token) withdraws a2 and frees
    # its slot: a2 may start afresh. The same post without the CSRF token is refused.
    researcher = httpx.Client(base_url=base, follow_redirects=False)
    assert researcher.post("/admin/login", data={"token": ADMIN}).status_code == 303
    csrf = re.search(r"name='csrf' value='([^']+)'", researcher.get("/admin").text).group(1)
    assert researcher.post("/admin/reset", data={"pid": "a2"}).status_code == 403
    r = researcher.post("/admin/reset", data={"pid": "a2", "csrf": csrf})
    assert r.status_code == 303 and "reset" in r.headers["location"] and ADMIN not in r.headers["location"]
    assert httpx.get(base + "/api/state", headers={"Authorization": "Bearer " + a2["token"]}).status_code == 401
    fresh = _session(base, pid="a2").json()
    assert fresh["token"] != a2["token"] and fresh["stage_index"] == 0
    r = _session(base, pid="a4")  # four new sessions this minute already (a3 counted too)
    assert r.status_code == 429 and "try again" in r.json()["error"]

    prog = httpx.get(base + "/admin/progress.json", headers=admin).json()
    rows = {p["pid"]: p for p in prog["participants"]}
    assert rows["a1"]["study_id"] == "S1" and rows["a1"]["session_id"] == "X1"
    withdrawn = [p for p in rows.values() if p["withdrawn"]]
    assert len(withdrawn) == 1 and withdrawn[0]["pid"].startswith("a2~reset")
    assert sorted(p["number"] for p in rows.values() if not p["slot_released"]) == [0, 1]
    assert set(prog["balance"]["held"]) == {"first_in_layout", "round_agent", "layout_position", "label_agent",
                                            "agent_index"}
    page = researcher.get("/admin").text
    assert "Counterbalancing" in page and rows["a1"]["completion_code"] in page and "/admin/unlock" in page

    async def two_connections():
        url = base.replace("http", "ws") + "/ws?token=" + moved["token"]
        async with websockets.connect(url) as first:
            async with websockets.connect(url):
                msg = json.loads(await asyncio.wait_for(first.recv(), 10))
                try:
                    await asyncio.wait_for(first.recv(), 10)
                    closed = False
                except websockets.ConnectionClosed:
                    closed = True
                return msg, closed

    msg, closed = asyncio.run(two_connections())
    assert msg == {"type": "replaced"} and closed


def test_a_flood_of_made_up_ids_leaves_a_real_participant_able_to_start(make_server):
    """500 concurrent new sessions with made-up ids from one client (127.0.0.1; in Prolific's form,
    so that they pass the format check) get at most that client's budget of sessions, none of which
    counts for the cap before consent; a participant from another address (127.0.0.2) then starts,
    consents and plays. Once the client's budget is spent, a taken and a free id get the same answer."""
    import secrets

    srv = make_server(require_pid=True, max_participants=150, new_sessions_per_minute=120,
                      new_sessions_per_client_per_minute=10)
    base = srv.base
    assert _session(base, pid="made-up-1").status_code == 400  # not a Prolific id

    async def flood() -> list[int]:
        limits = httpx.Limits(max_connections=50)
        async with httpx.AsyncClient(base_url=base, limits=limits, timeout=60) as client:
            async def one() -> int:
                return (await client.post("/api/session", json={"pid": secrets.token_hex(12)})).status_code
            return await asyncio.gather(*(one() for _ in range(500)))

    import time

    t0 = time.monotonic()
    codes = asyncio.run(flood())
    refilled = int((time.monotonic() - t0) * 10 / 60) + 1  # the client's bucket refills 10 a minute
    assert codes.count(200) <= 10 + refilled and codes.count(200) + codes.count(429) == 500, sorted(set(codes))
    taken = httpx.get(base + "/admin/progress.json", headers={"Authorization": f"Bearer {ADMIN}"}).json()
    taken_pid = taken["participants"][0]["pid"]
    same = [_session(base, pid=p) for p in (taken_pid, secrets.token_hex(12))]
    assert [r.status_code for r in same] == [429, 429] and same[0].json() == same[1].json()

    real_pid = "5f0c9e1a2b3c4d5e6f70819a"
    with httpx.Client(transport=httpx.HTTPTransport(local_address="127.0.0.2"), timeout=30) as real:
        r = real.post(base + "/api/session", json={"pid": real_pid})
        assert r.status_code == 200, r.text
        token = r.json()["token"]
        assert _consent(base, token, real).status_code == 200

    async def play() -> str:
        st = httpx.get(base + "/api/state", headers={"Authorization": "Bearer " + token}).json()
        while st["stage"]["kind"] not in ("tutorial", "round"):
            kind = st["stage"]["kind"]
            answer = {"demographics": {"age": 30, "gender": "Female"},
                      "check": {"keys": ["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight", " "], "width": 1200,
                                "height": 900, "touch": False}}.get(kind, {})
            st = httpx.post(base + "/api/submit", json={"stage_index": st["stage_index"], "kind": kind,
                                                       "answer": answer},
                            headers={"Authorization": "Bearer " + token}).json()
        async with websockets.connect(base.replace("http", "ws") + "/ws?token=" + token) as ws:
            await ws.send('{"type":"start"}')
            return json.loads(await asyncio.wait_for(ws.recv(), 30))["type"]

    assert asyncio.run(play()) == "round"  # the real participant plays
