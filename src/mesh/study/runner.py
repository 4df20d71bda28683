"""Start a study server: in this process on a socket bound first (``mesh study serve``), or as a
subprocess on 127.0.0.1 (for simulations, benchmarks and tests)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import tomllib
import urllib.request
from pathlib import Path
from typing import Any

from mesh.errors import MeshError
from mesh.study.config import load_config
from mesh.study.sockets import bind_socket, socket_url  # noqa: F401  re-exported: mesh study serve binds here


def _toml_value(k: str, v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return f"[{', '.join(json.dumps(str(x)) for x in v)}]"
    if isinstance(v, dict):  # an inline table (e.g. orders = {layout = {seer = 0, ...}})
        return "{" + ", ".join(f"{json.dumps(str(key))} = {_toml_value(k, x)}" for key, x in v.items()) + "}"
    raise TypeError(f"cannot write setting {k}={v!r} as TOML")


def dump_toml(values: dict[str, Any]) -> str:
    """TOML for settings of str, bool, int, float, lists of str and tables of those."""
    return "\n".join(f"{k} = {_toml_value(k, v)}" for k, v in values.items()) + "\n"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ServerProcess:
    """``with ServerProcess(db_url, step_ms=20) as srv: srv.base`` — a live server, stopped on exit."""

    def __init__(self, db_url: str, config_path: str | None = None, port: int | None = None,
                 admin_token: str = "bench-admin-token", **overrides: Any):
        self.db_url = db_url
        self.admin_token = admin_token
        self.port = port or free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self._dir = tempfile.TemporaryDirectory(prefix="mesh-study-")
        self.config_path = config_path
        if overrides:
            values: dict[str, Any] = {}
            if config_path:
                load_config(config_path)  # a bad file fails here, in one sentence
                values = tomllib.loads(Path(config_path).read_text(encoding="utf-8"))
            values.update(overrides)
            cfg = Path(self._dir.name) / "study.toml"
            cfg.write_text(dump_toml(values), encoding="utf-8")
            self.config_path = str(cfg)
        self.proc: subprocess.Popen | None = None
        self.log = Path(self._dir.name) / "server.log"

    def start(self, timeout_s: float = 600.0) -> ServerProcess:
        """Start the server and wait until it answers ``/healthz`` (its warm-up compiles the engine and
        builds the agents: minutes on a loaded machine, hence the long ``timeout_s``); a server that
        exits at start fails at once."""
        cmd = [sys.executable, "-m", "mesh", "study", "serve", "--db", self.db_url, "--port", str(self.port)]
        if self.config_path:
            cmd += ["--config", self.config_path]
        env = {**os.environ, "MESH_STUDY_ADMIN_TOKEN": self.admin_token}
        self._logfh = open(self.log, "ab")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(cmd, env=env, stdout=self._logfh, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise MeshError(f"the study server exited at start: {self.log.read_text(errors='replace')[-800:]}")
            try:
                with urllib.request.urlopen(self.base + "/healthz", timeout=1) as r:
                    if r.status == 200:
                        return self
            except OSError:
                time.sleep(0.1)
        self.stop()
        raise MeshError(f"the study server did not answer /healthz within {timeout_s:g} s.")

    def kill(self) -> None:
        """SIGKILL, as in the fault test."""
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(10)

    def stop(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.kill()
        if getattr(self, "_logfh", None):
            self._logfh.close()

    def metrics(self, reset: bool = False) -> dict:
        req = urllib.request.Request(self.base + "/admin/metrics" + ("?reset=1" if reset else ""),
                                     headers={"Authorization": f"Bearer {self.admin_token}"})
        with urllib.request.urlopen(req, timeout=10) as r:
            return json.loads(r.read())

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
        self._dir.cleanup()
