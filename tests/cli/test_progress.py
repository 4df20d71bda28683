"""Progress goes to stderr (a live display on a terminal, timed lines in a log), results stay on stdout,
and ``--json`` read by a script shows none."""

from __future__ import annotations

import json
import os
import pty
import subprocess
import sys
import threading
import time

from mesh.cli import progress as progress_mod
from mesh.cli.progress import progress, quiet_for


def _run_with_terminal_stderr(args: list[str]) -> tuple[int, str, bytes]:
    """Run ``python -m mesh ARGS`` with stderr on a pseudo-terminal and stdout on a pipe."""
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "mesh", *args], stdout=subprocess.PIPE, stderr=slave, text=True,
                            env={**os.environ, "TERM": "xterm", "COLUMNS": "120"})
    os.close(slave)
    err = bytearray()

    def drain() -> None:  # the live display must never block on a full terminal buffer
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                return
            if not chunk:
                return
            err.extend(chunk)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    out = proc.stdout.read()
    proc.wait(120)
    reader.join(5)
    os.close(master)
    return proc.returncode, out, bytes(err)


def test_terminal_progress_on_stderr_and_plain_results_on_stdout():
    code, out, err = _run_with_terminal_stderr(["data", "list", "--layout", "cramped_room"])
    assert code == 0 and b"loading the trials" in err
    lines = out.splitlines()
    assert len(lines) == 16 and all(line.startswith("cramped_room-") for line in lines) and "\x1b" not in out


def test_json_for_a_script_shows_no_progress():
    code, out, err = _run_with_terminal_stderr(["data", "list", "--layout", "cramped_room", "--json"])
    assert code == 0 and len(json.loads(out)) == 16 and b"loading" not in err
    assert quiet_for(True) is (not sys.stdout.isatty()) and quiet_for(False) is False


def test_a_log_gets_a_line_every_few_seconds(monkeypatch, capsys):
    monkeypatch.setattr(progress_mod, "LOG_EVERY_S", 0.05)
    with progress("fitting", total=4) as step:
        step(2, description="fitting cramped_room")
        time.sleep(0.3)
    err = capsys.readouterr().err
    assert "fitting cramped_room: 2/4 after 0 s" in err.splitlines()
    with progress("quick"):
        pass  # a wait shorter than LOG_EVERY_S prints nothing
    with progress("quiet", quiet=True) as step:
        step()
        time.sleep(0.2)
    assert capsys.readouterr().err == ""
