"""What the study server's handlers share: the config, the store, the game scheduler, the live
connections, the clock, and the server's start and stop (the app's lifespan)."""

from __future__ import annotations

import asyncio
import contextlib
import gc
import secrets
import sys
from collections.abc import Callable, Coroutine
from typing import Any

from mesh import __version__
from mesh.study.admin_auth import AdminSessions, check_admin_token
from mesh.study.clock import WALL_CLOCK, Clock, VirtualClock
from mesh.study.config import StudyConfig
from mesh.study.connection import Connection
from mesh.study.db import Store
from mesh.study.game import Scheduler
from mesh.study.record import RoundRecord
from mesh.study.warmup import hashes_for, layout_texts, warm_up
from mesh.study.web import ClientBuckets, TokenBucket, static_files


class StudyState:
    """State shared by the handlers: config, store, scheduler, live connections and the clock.

    ``cfg.lockstep`` (simulations only): games step when their players send their steps, and every
    stored time is the participants' simulated time (:class:`mesh.study.clock.VirtualClock`).
    """

    def __init__(self, cfg: StudyConfig, db_url: str, quiet: bool = False):
        self.cfg = cfg
        self.db_url = db_url
        self.quiet = quiet
        self.admin_token = cfg.resolved_admin_token()
        check_admin_token(self.admin_token)  # a weak one is refused at start
        self.admin_sessions = AdminSessions(self.admin_token)
        self.clock: Clock = VirtualClock() if cfg.lockstep else WALL_CLOCK
        self.store: Store | None = None
        self.scheduler: Scheduler | None = None
        self.conns: dict[int, Connection] = {}
        self.static = static_files()
        self.finishing: set[asyncio.Task] = set()
        self.allowed = cfg.allowed_pids()
        self.new_sessions = TokenBucket(cfg.new_sessions_per_minute)
        self.client_sessions = ClientBuckets(cfg.new_sessions_per_client_per_minute)
        self.run_id: int | None = None
        self.agent_hashes: dict[str, str] = {}

    def spawn(self, coro: Coroutine) -> None:
        """Run ``coro`` as a task the server waits for when it stops."""
        task = asyncio.get_running_loop().create_task(coro)
        self.finishing.add(task)
        task.add_done_callback(self.finishing.discard)

    def touch(self, pk: int) -> None:
        self.store.submit(self.store.touch, pk)

    def is_live(self, conn: Connection) -> bool:
        """Whether ``conn`` is open and still its participant's connection (not replaced by another tab)."""
        return not conn.closed and self.conns.get(conn.pk) is conn

    @contextlib.asynccontextmanager
    async def lifespan(self, on_finish: Callable[[RoundRecord], None]) -> Any:
        """Open the store, record the run, start the scheduler; on exit stop the games and the store."""
        self.store = Store(self.db_url, clock=self.clock)
        if hashes_for(self.cfg) is None:  # not built yet in this process (mesh study serve builds them first)
            await asyncio.get_running_loop().run_in_executor(None, warm_up, self.cfg)
        self.agent_hashes = hashes_for(self.cfg) or {}  # this study's agents only
        self.run_id = self.store.record_run(__version__, self.cfg.public_settings(), self.agent_hashes,
                                            layout_texts(self.cfg))
        gc.collect()
        gc.freeze()  # long-lived objects (numba, numpy, the app) leave the collector's generations
        gc.set_threshold(20_000, 20, 20)
        recovered = self.store.recover()
        self.scheduler = Scheduler(self.store, flush_s=self.cfg.flush_s, on_finish=on_finish)
        self.scheduler.start()
        gc.callbacks.append(self.scheduler.metrics.gc_callback)
        if not self.admin_token:
            self.admin_token = secrets.token_urlsafe(18)
            self.admin_sessions.admin_token = self.admin_token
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
