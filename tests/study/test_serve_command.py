"""``mesh study serve``: the address is checked before anything slow, the start-up is told on stderr
without a terminal too, and the URL it prints (with the port ``--port 0`` chose) answers at once."""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import urllib.request

import pytest
from study_helpers import FAST

from mesh.cli import main
from mesh.study.runner import dump_toml


def _forbid_slow_work(monkeypatch) -> None:
    def fail(*a, **k):
        raise AssertionError("the server started its slow work although the address cannot be bound")

    for target in ("mesh.study.config.load_config", "mesh.study.server.warm_up"):
        monkeypatch.setattr(target, fail)


def _serve(args: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as stop:
        main(["study", "serve", *args])
    out, err = capsys.readouterr()
    return stop.value.code, out, err


def test_a_host_of_another_machine_is_one_sentence(monkeypatch, capsys):
    _forbid_slow_work(monkeypatch)
    code, out, err = _serve(["--host", "1.2.3.4"], capsys)
    assert code == 1 and out == "" and err == "error: cannot listen on 1.2.3.4:8000: 1.2.3.4 is not an address of this machine.\n"
    code, _, err = _serve(["--host", "no-such-host.invalid", "--port", "0"], capsys)
    assert code == 1 and err.count("\n") == 1 and "no-such-host.invalid is neither an address nor a name" in err


def test_a_busy_port_is_one_sentence(monkeypatch, capsys):
    _forbid_slow_work(monkeypatch)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        code, out, err = _serve(["--port", str(port)], capsys)
    assert code == 1 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"error: cannot listen on 127.0.0.1:{port}: the port is in use")


def test_port_0_prints_the_chosen_port_once_it_answers(tmp_path):
    config = tmp_path / "study.toml"
    config.write_text(dump_toml({**FAST, "tutorial": False}), encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "mesh", "study", "serve", "--port", "0", "--config", str(config),
                             "--db", f"sqlite:///{tmp_path}/study.db"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = proc.stdout.readline()
        match = re.search(r"serving on http://127\.0\.0\.1:(\d+)/", line)
        assert match, line
        port = int(match.group(1))
        assert port != 0
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=5) as r:  # no retry: it listens
            assert r.status == 200
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)


def test_without_a_terminal_the_start_up_is_told_on_stderr(tmp_path):
    """stderr piped (a log file, a service manager): one line per stage and per agent built."""
    config = tmp_path / "study.toml"
    config.write_text(dump_toml({**FAST, "layouts": ["cramped_room"], "agents": ["greedy", "baseline"]}),
                      encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "mesh", "study", "serve", "--port", "0", "--config", str(config),
                             "--db", f"sqlite:///{tmp_path}/study.db"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()  # once it listens
        assert "serving on http://127.0.0.1:" in line, line
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    lines = [ln for ln in err.splitlines() if ln.startswith("mesh study: ")]
    assert lines[0] == "mesh study: building the agents (greedy, baseline) and compiling the engine (3 builds)", err
    built = [ln for ln in lines if ln.startswith("mesh study: built ")]
    assert len(built) == 3 and built[-1].endswith("[3/3]"), err
    baseline = next(ln for ln in built if "built baseline for cramped_room" in ln)
    assert re.search(r"\(artefacts [0-9a-f]{16} from .+\) \[\d/3\]$", baseline), baseline
    assert any("built greedy for cramped_room (artefacts builtin)" in ln for ln in built), err
    assert any(ln.startswith("mesh study: agents built in ") for ln in lines), err
    assert "Traceback" not in err
