"""One participant's WebSocket as the server holds it: an outbox drained by a sender task, and the
game (or the chef of a pair game) being played."""

from __future__ import annotations

import asyncio
from collections import deque
from typing import Any

from starlette.websockets import WebSocket


class Connection:
    """A participant's WebSocket. A slow client loses frames (the newest is dropped once 64 wait),
    never control messages."""

    MAX_QUEUED = 64

    def __init__(self, ws: WebSocket, pk: int):
        self.ws = ws
        self.pk = pk
        self.outbox: deque[str | None] = deque()
        self.wake = asyncio.Event()
        self.game: Any = None  # a Game, or a PairSide of a PairGame
        self.sender: asyncio.Task | None = None
        self.closed = False

    def push(self, msg: str | None) -> None:
        """Queue ``msg`` for the browser (None: close the socket once the queue is sent)."""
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
