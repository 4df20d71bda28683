"""Fixtures: study servers on 127.0.0.1 in subprocesses, with short rounds."""

from __future__ import annotations

import pytest
from study_helpers import ADMIN, FAST

from mesh.study.runner import ServerProcess


@pytest.fixture
def make_server(tmp_path):
    """``make_server(**overrides)`` starts a server (fast settings by default); all are stopped at the end."""
    started: list[ServerProcess] = []

    def make(db_url: str | None = None, **overrides) -> ServerProcess:
        cfg = {**FAST, **overrides}
        srv = ServerProcess(db_url or f"sqlite:///{tmp_path}/study.db", admin_token=ADMIN, **cfg)
        started.append(srv)
        return srv.start()

    yield make
    for srv in started:
        srv.stop()


@pytest.fixture(scope="module")
def shared_server(tmp_path_factory):
    """One fast server for the module's tests."""
    tmp = tmp_path_factory.mktemp("study")
    srv = ServerProcess(f"sqlite:///{tmp}/study.db", admin_token=ADMIN, **FAST)
    srv.start()
    yield srv
    srv.stop()
