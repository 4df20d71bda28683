"""Progress on stderr for every command that waits: a live rich bar (or spinner) on a terminal, a line
every few seconds in a log file or pipe, nothing under ``--json`` when stdout is not a terminal.

``with progress("evaluating", total=10) as step: ... step()`` advances by one; ``step(0, description=x)``
renames the task and ``step(0, total=n)`` sets its count once it is known. Without ``total`` it is a spinner with the elapsed time, for waits that have
no count (loading models, fetching a file). On a terminal rich redraws the elapsed time several
times a second, so the command never sits silent, and removes the bar when the wait ends. Results
go to stdout after the ``with`` block (rich is told not to capture stdout, so they stay on stdout).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
)

# In a log file or pipe: a line saying how far the wait has come, every LOG_EVERY_S seconds (a wait
# shorter than that prints nothing).
LOG_EVERY_S = 10.0


def stderr_console() -> Console:
    """The console every progress display and note of the CLI writes to."""
    return Console(stderr=True)


def quiet_for(as_json: bool) -> bool:
    """Under ``--json`` with stdout not a terminal (a script reads it) the command shows no progress."""
    return as_json and not sys.stdout.isatty()


def loading(command: str, quiet: bool = False):
    """The ``loading mesh <command>`` spinner shown while a command body imports its work (torch, the
    engine, the server): the command never sits silent while its libraries load."""
    return progress(f"loading {command}", quiet=quiet)


@contextmanager
def progress(description: str, total: int | None = None, quiet: bool = False) -> Iterator[Callable[..., None]]:
    """Show that ``description`` is under way; yields ``step(n=1, description=None, total=None)``."""
    if quiet:
        yield lambda n=1, description=None, total=None: None
        return
    console = stderr_console()
    if console.is_terminal:
        # a bar without a total pulses (and fills once step() gives one); n/N only for a count known at once
        columns = [SpinnerColumn(), TextColumn("{task.description}"), BarColumn()]
        columns += [MofNCompleteColumn()] if total is not None else []
        with Progress(*columns, TimeElapsedColumn(), console=console, transient=True, redirect_stdout=False) as bar:
            task = bar.add_task(description, total=total)

            def step(n: int = 1, description: str | None = None, total: int | None = None) -> None:
                changes = {"description": description, "total": total}
                bar.update(task, advance=n, **{k: v for k, v in changes.items() if v is not None})

            yield step
        return
    # Not a terminal: a timer thread reports the wait (rich would only print the final state).
    started = time.monotonic()
    state = {"done": 0, "name": description, "total": total}
    stop = threading.Event()

    def report() -> None:
        while not stop.wait(LOG_EVERY_S):
            count = f" {state['done']}/{state['total']}" if state["total"] is not None else ""
            print(f"{state['name']}:{count} after {time.monotonic() - started:.0f} s", file=sys.stderr, flush=True)

    def step(n: int = 1, description: str | None = None, total: int | None = None) -> None:
        state["done"] += n
        state["name"] = description or state["name"]
        state["total"] = total if total is not None else state["total"]

    ticker = threading.Thread(target=report, name="mesh-progress", daemon=True)
    ticker.start()
    try:
        yield step
    finally:
        stop.set()
        ticker.join()
