"""Thousands of malformed WebSocket frames and HTTP requests while real games run: the server stays
up, never answers 5xx, and the games keep ticking and complete with every step."""

from __future__ import annotations

import asyncio
import json
import random

import httpx
import websockets
from study_helpers import counts

from mesh.study.bot import Bot

WS_FRAMES = 3000
HTTP_REQUESTS = 1500


def _bad_frames(rng: random.Random) -> list:
    fixed = [
        "", "{", "[]", "null", "1", '"key"', "{}", '{"type":1}', '{"type":"key"}', '{"type":"key","a":-1}',
        '{"type":"key","a":6}', '{"type":"key","a":1.5}', '{"type":"key","a":true}', '{"type":"key","a":"1"}',
        '{"type":"key","a":1,"k":"Escape"}', '{"type":"key","a":1,"ts":"now"}', '{"type":"key","a":1,"ts":1e999}',
        '{"type":"key","a":1,"ts":NaN}', '{"type":"nope"}', '{"type":"admin"}', "[" * 1500 + "]" * 1500,
        '{"type":"key","a":' + "9" * 500 + "}", "x" * 3000, '{"__proto__":{"type":"start"}}',
        b"\x00\xff\xfe binary", b"", json.dumps({"type": "key", "a": 1, "k": "A" * 1000}),
    ]
    out = []
    for i in range(WS_FRAMES):
        if i % 3 == 0:
            out.append(rng.choice(fixed))
        elif i % 3 == 1:
            out.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 64))))
        else:
            out.append("".join(chr(rng.randint(32, 0x2FFF)) for _ in range(rng.randint(1, 80))))
    return out


async def _ws_fuzz(base: str, token: str, rng: random.Random) -> dict:
    frames = _bad_frames(rng)
    sent = closed = 0
    url = base.replace("http", "ws") + "/ws?token=" + token
    i = 0
    while i < len(frames):
        try:
            async with websockets.connect(url, max_size=2**20) as ws:
                while i < len(frames):
                    await ws.send(frames[i])
                    sent += 1
                    i += 1
                    if i % 50 == 0:
                        await asyncio.sleep(0.01)
        except websockets.ConnectionClosed:
            closed += 1
            i += 1
        except OSError:
            closed += 1
    rejected = 0
    for bad in ["", "x" * 40, "' OR 1=1 --", "../../etc/passwd", "%00"]:
        try:
            async with websockets.connect(base.replace("http", "ws") + "/ws?token=" + bad) as ws:
                await ws.recv()
        except (websockets.InvalidStatus, websockets.ConnectionClosed):
            rejected += 1
    return {"sent": sent, "closed_by_server": closed, "rejected_connects": rejected}


async def _http_fuzz(base: str, rng: random.Random) -> dict:
    paths = ["/", "/api/session", "/api/state", "/api/submit", "/admin", "/admin/export.zip", "/static/app.js",
             "/static/../../../../etc/passwd", "/static/%2e%2e%2f%2e%2e%2fetc%2fpasswd", "/static/..\\..\\x",
             "/%00", "/" + "a" * 4000, "/api/../admin", "/ws", "/healthz?x=" + "%ff" * 100, "/static/%00.js",
             "/admin?token=", "/admin?token[]=1", "/api/session?pid=../../x"]
    bodies = [b"", b"{", b"[]", b"null", b'{"pid": 5}', b'{"pid": "../../etc/passwd"}', b'{"pid": "' + b"a" * 100 + b'"}',
              b'{"token": 123}', b'{"stage_index": "0", "kind": [], "answer": 1}', b"\xff\xfe\x00",
              b"[" * 5000 + b"]" * 5000, b"x" * 20000, b'{"stage_index": 0, "kind": "consent", "answer": {"agree": 1}}']
    methods = ["GET", "POST", "PUT", "DELETE", "PATCH", "OPTIONS", "HEAD"]
    statuses: dict[int, int] = {}
    async with httpx.AsyncClient(base_url=base, timeout=20) as client:
        for i in range(HTTP_REQUESTS):
            headers = {}
            if i % 4 == 0:
                headers["Authorization"] = rng.choice(["Bearer", "Bearer " + "x" * 200, "Basic Zm9vOmJhcg==", "Bearer %00"])
            if i % 7 == 0:
                headers["Content-Type"] = rng.choice(["application/json", "text/plain", "multipart/form-data"])
            r = await client.request(rng.choice(methods), rng.choice(paths), content=rng.choice(bodies),
                                     headers=headers)
            statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
            if "root:" in r.text:
                raise AssertionError("a request reached the file system")
    return {"requests": HTTP_REQUESTS, "statuses": statuses}


async def _raw_tcp(port: int) -> int:
    n = 0
    for junk in [b"\x16\x03\x01\x00\xa5\x01\x00", b"GET / HTTP/9.9\r\n\r\n", b"\r\n" * 100, b"GET /ws HTTP/1.1\r\nUpgrade: websocket\r\n\r\n"]:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        writer.write(junk)
        await writer.drain()
        try:
            await asyncio.wait_for(reader.read(1000), 2)
        except TimeoutError:
            pass
        writer.close()
        n += 1
    return n


def test_fuzz_does_not_disturb_other_games(make_server):
    srv = make_server(step_ms=50.0, round_s=8.0, tutorial=False, layouts=["cramped_room"], agents=["greedy"],
                      labels=["A"], max_games=50, demographics=False, device_check=False)
    rng = random.Random(1234)

    async def scenario():
        players = [Bot(srv.base, f"fair-{i}", human_agent="keys", seed=i, max_stages=3) for i in range(4)]
        fuzzer = Bot(srv.base, "fuzzer", max_stages=2)  # consent + instructions: its next stage is a round
        await fuzzer.run()
        srv.metrics(reset=True)
        results = await asyncio.gather(*(p.run() for p in players), _ws_fuzz(srv.base, fuzzer.token, rng),
                                       _http_fuzz(srv.base, random.Random(99)), _raw_tcp(srv.port))
        return results

    *games, ws_stats, http_stats, tcp = asyncio.run(scenario())
    metrics = srv.metrics()
    assert httpx.get(srv.base + "/healthz").status_code == 200
    assert ws_stats["sent"] + ws_stats["closed_by_server"] >= WS_FRAMES and ws_stats["rejected_connects"] == 5
    assert not [s for s in http_stats["statuses"] if s >= 500], http_stats
    assert tcp == 4
    for g in games:
        assert not g.error and len(g.rounds) == 1, g.error
    c = counts(srv.db_url)
    fair = [(n, k) for n, k in c["steps_per_done_round"]]
    assert len(fair) >= 4 and all(n == k == 160 for n, k in fair[:4])
    # A sanity bound only (timing is measured by `mesh bench study`): the games kept ticking.
    assert metrics["p99_ms"] < 500.0, metrics
    print("fuzz:", ws_stats, http_stats, {k: metrics[k] for k in ("ticks", "p99_ms", "max_ms")})
