"""Fixtures: study servers on 127.0.0.1 in subprocesses, with short rounds; study databases on
SQLite and, when ``MESH_TEST_POSTGRES_URL`` names a server (``.ci/run`` starts one), PostgreSQL."""

from __future__ import annotations

import os
import secrets

import pytest
import sqlalchemy as sa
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


POSTGRES_ENV = "MESH_TEST_POSTGRES_URL"


@pytest.fixture
def postgres_url():
    """A fresh, empty database on the PostgreSQL server of ``$MESH_TEST_POSTGRES_URL``, dropped afterwards."""
    base = os.environ.get(POSTGRES_ENV)
    if not base:
        pytest.skip(f"{POSTGRES_ENV} is not set (.ci/run starts a PostgreSQL server and sets it)")
    name = "mesh_t_" + secrets.token_hex(4)
    admin = sa.create_engine(base, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(sa.text(f"CREATE DATABASE {name}"))
    url = sa.engine.make_url(base).set(database=name).render_as_string(hide_password=False)
    yield url
    with admin.connect() as c:
        c.execute(sa.text(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
    admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request, tmp_path):
    """The same test on SQLite and on PostgreSQL (skipped with a reason when no server is configured)."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path}/study.db"
    return request.getfixturevalue("postgres_url")
