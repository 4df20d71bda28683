"""The listening socket of a study or ``mesh play`` server, bound before anything slow (standard library only,
so that ``mesh play`` prints its URL before torch loads)."""

from __future__ import annotations

import errno
import socket

from mesh.errors import MeshError


def bind_socket(host: str, port: int) -> socket.socket:
    """A TCP socket bound to ``host:port`` (port 0: any free one), not yet listening.

    Binding is the check that a wrong host or a busy port fails at once, in one sentence, before
    seconds of warming up; uvicorn then listens on this very socket. Connections before that are
    refused, not queued, so a URL printed once the server listens answers at once.
    """
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                                             flags=socket.AI_PASSIVE)[0]
    except socket.gaierror:
        raise MeshError(f"cannot listen on {host}:{port}: {host} is neither an address nor a name this "
                        "machine can resolve.") from None
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn does: restarts need no wait
    try:
        sock.bind(address)
    except OSError as exc:
        sock.close()
        reason = {errno.EADDRNOTAVAIL: f"{host} is not an address of this machine",
                  errno.EADDRINUSE: "the port is in use (choose another --port, or --port 0 for any free one)",
                  errno.EACCES: "permission denied (ports below 1024 need privileges)"}.get(
                      exc.errno, (exc.strerror or str(exc)).lower())
        raise MeshError(f"cannot listen on {host}:{port}: {reason}.") from None
    return sock


def socket_url(sock: socket.socket) -> str:
    """``http://host:port/`` of a bound socket, with the port the system chose for port 0."""
    host, port = sock.getsockname()[:2]
    return f"http://[{host}]:{port}/" if ":" in host else f"http://{host}:{port}/"
