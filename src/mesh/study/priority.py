"""Background work that must not delay the games: an export gives way to the game loop.

The study server's game loop ticks every ``step_ms`` in real time; an export (pandas tables, the
trial replay, the zip) is CPU work that can wait. :func:`background_priority` makes the calling
process the host's lowest priority: nice 19 and, on Linux, the ``SCHED_IDLE`` policy (it runs only
when a core would otherwise idle), so a tick that wakes up preempts it at once.
"""

from __future__ import annotations

import os
import runpy
import sys


def background_priority(idle: bool = True) -> str:
    """Lower this process's CPU priority as far as an unprivileged process may; returns what was set."""
    done = []
    try:
        os.nice(19 - os.nice(0))
        done.append("nice 19")
    except OSError:
        pass
    if idle and hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_IDLE"):
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
            done.append("SCHED_IDLE")
        except OSError:
            pass
    return ", ".join(done) or "unchanged"


def main(argv: list[str] | None = None) -> int:
    """``python -m mesh.study.priority MODULE ARGS...``: run ``python -m MODULE ARGS...`` at background
    priority, lowered before the module (and pandas, numpy, ...) is even imported. The server starts
    its export this way: a ``preexec_fn`` would make Python fork the whole server process instead
    of spawning it."""
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print("usage: python -m mesh.study.priority MODULE [ARGS...]", file=sys.stderr)
        return 2
    background_priority()
    sys.argv = [args[0], *args[1:]]
    runpy.run_module(args[0], run_name="__main__", alter_sys=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
