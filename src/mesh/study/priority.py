"""Background work that must not delay the games: an export gives way to the game loop.

The study server's game loop ticks every ``step_ms`` in real time; an export (pandas tables, the
trial replay, the zip) is CPU work that can wait. :func:`background_priority` lowers the calling
process by :data:`BACKGROUND_NICE` (CFS then gives the server's ticks, at the caller's priority, about
three times its share, and a tick that wakes up preempts it). Not nice 19 or ``SCHED_IDLE``: on a host
kept busy by other processes at normal priority those get almost no CPU, and an export of a
four-round study did not finish in 120 s at load 10 on 2 cores.
"""

from __future__ import annotations

import os
import sys

BACKGROUND_NICE = 5  # added to the caller's nice value (weight 335 against 1,024 at nice 0)


def background_priority() -> str:
    """Lower this process's CPU priority by :data:`BACKGROUND_NICE`; returns what was set."""
    try:
        return f"nice {os.nice(BACKGROUND_NICE)}"
    except OSError:
        return "unchanged"


def background_command(module: str, *args: str) -> list[str]:
    """The command line of a child process that runs ``module``'s ``main(args)`` at background priority,
    lowered before the module (and pandas, numpy, ...) is even imported; its exit status is ``main``'s.
    The server starts its export this way: a ``preexec_fn`` would make Python fork the whole server
    process instead of spawning it."""
    code = ("import sys; from mesh.study.priority import background_priority; background_priority(); "
            f"from {module} import main; raise SystemExit(main(sys.argv[1:]))")
    return [sys.executable, "-c", code, *args]
