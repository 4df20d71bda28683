"""Serving the study on an address already bound (``mesh study serve``): the agents built, the app run
by uvicorn on that socket until interrupted."""

from __future__ import annotations

import socket
import sys
from collections.abc import Callable
from contextlib import AbstractContextManager, ExitStack, nullcontext

import uvicorn

from mesh.study import server
from mesh.threads import single_blas_thread


def serve_on(sock: socket.socket, cfg, db_url: str, on_listening: Callable[[], None] | None = None,
             status: Callable[[str], AbstractContextManager] = lambda _what: nullcontext(), quiet: bool = False) -> None:
    """Run the study server of ``cfg`` on the bound ``sock`` until interrupted; ``on_listening()`` is
    called once it accepts connections (after its agents are built and its database is open).

    Builds the agents first (:func:`mesh.study.server.warm_up`, inside ``status("building ...")``, a
    progress display), as ``mesh.study.server.serve`` does.
    """
    sys.setswitchinterval(0.0005)  # hand the GIL back to the game loop quickly after DB work
    single_blas_thread().__enter__()  # one BLAS thread for the whole server process (see mesh.threads)
    with status(f"building the agents ({', '.join(cfg.agents)}) and compiling the engine"):
        server.warm_up(cfg)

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
                                ws_max_size=server.MAX_WS_TEXT * 2, ws_ping_interval=20.0, ws_ping_timeout=20.0,
                                limit_concurrency=2000, timeout_keep_alive=10, access_log=False, server_header=False)
        Server(config).run(sockets=[sock])
    finally:
        starting.close()
