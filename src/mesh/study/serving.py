"""Serving the study on an address already bound (``mesh study serve``): the agents built, the app run
by uvicorn on that socket until interrupted."""

from __future__ import annotations

import socket
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, ExitStack, contextmanager

import uvicorn

from mesh.study import server
from mesh.study.game_socket import MAX_WS_TEXT
from mesh.study.warmup import warm_up_jobs
from mesh.threads import single_blas_thread


@contextmanager
def _no_display(_what: str, total: int | None = None) -> Iterator[None]:
    yield None


def _stage_lines(quiet: bool) -> Callable[[str], None]:
    """``say(line)``: ``mesh study: <line>`` on stderr when it is not a terminal (a terminal shows the
    progress display instead); nothing when ``quiet``."""
    if quiet or sys.stderr.isatty():
        return lambda _line: None
    return lambda line: print(f"mesh study: {line}", file=sys.stderr, flush=True)


def serve_on(sock: socket.socket, cfg, db_url: str, on_listening: Callable[[], None] | None = None,
             status: Callable[..., AbstractContextManager] | None = None, quiet: bool = False) -> None:
    """Run the study server of ``cfg`` on the bound ``sock`` until interrupted; ``on_listening()`` is
    called once it accepts connections (after its agents are built and its database is open).

    Builds the agents first (:func:`mesh.study.server.warm_up`, inside ``status("building ...",
    total=n)``, a progress display that yields ``step(n, description=...)``, as ``mesh.cli.progress``
    does). When stderr is not a terminal (a log file, a pipe, a
    service manager) every stage and every agent built is also one line on stderr (unless ``quiet``).
    """
    sys.setswitchinterval(0.0005)  # hand the GIL back to the game loop quickly after DB work
    single_blas_thread().__enter__()  # one BLAS thread for the whole server process (see mesh.threads)
    say = _stage_lines(quiet)
    status = status or _no_display
    jobs = len(warm_up_jobs(cfg))
    what = f"building the agents ({', '.join(cfg.agents)}) and compiling the engine"
    say(f"{what} ({jobs} builds)")
    started = time.monotonic()
    with status(what, total=jobs) as step:
        done = 0

        def built(line: str) -> None:
            nonlocal done
            done += 1
            say(f"{line} [{done}/{jobs}]")
            if step is not None:
                step(1, description=line)

        server.warm_up(cfg, step=built)
    say(f"agents built in {time.monotonic() - started:.1f} s; opening the database and starting to listen")

    class Server(uvicorn.Server):
        async def startup(self, sockets=None):
            await super().startup(sockets=sockets)
            starting.close()
            if self.started and on_listening is not None:
                on_listening()

    starting = ExitStack()  # a display until the server listens (opening the store, recovering rounds)
    try:
        starting.enter_context(status("opening the database and starting to listen"))
        config = uvicorn.Config(server.create_app(cfg, db_url, quiet=quiet), log_level="warning",
                                ws_max_size=MAX_WS_TEXT * 2, ws_ping_interval=20.0, ws_ping_timeout=20.0,
                                limit_concurrency=2000, timeout_keep_alive=10, access_log=False, server_header=False)
        Server(config).run(sockets=[sock])
    finally:
        starting.close()
