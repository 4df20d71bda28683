"""What ``mesh study serve`` does once it runs (its options: :mod:`mesh.cli.study.serve`): binds the address, then loads the server."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from mesh.cli.lazy import load
from mesh.cli.outputs import check_database
from mesh.cli.progress import progress
from mesh.study import config as study_config
from mesh.study.admin_auth import check_admin_token
from mesh.study.locations import default_study_db
from mesh.study.runner import bind_socket, socket_url
from mesh.study.schema import open_engine


def serve(config: Path | None, db: str | None, host: str, port: int) -> None:
    """The work of ``mesh study serve`` (its options: :mod:`mesh.cli.study.serve`)."""
    sock = bind_socket(host, port)  # a wrong host or a busy port: one sentence, before anything slow
    with sock:
        with progress("reading the study's configuration and opening its database"):
            cfg = study_config.load_config(config)
            check_admin_token(cfg.resolved_admin_token())  # a weak token: one sentence, before anything slow
            url = db or cfg.db or default_study_db()
            check_database(url)
            open_engine(url).dispose()  # a bad URL fails here, in one sentence

        def listening() -> None:
            typer.echo(f"mesh study: serving on {socket_url(sock)} (database {url}, {len(cfg.layouts)} layouts, "
                       f"agents {', '.join(cfg.agents)}, {cfg.step_ms:g} ms steps)")
            sys.stdout.flush()

        with progress("starting the study server"):
            serve_on = load("mesh.study.serving:serve_on")  # agents, torch, Starlette: after the bind
        serve_on(sock, cfg, url, on_listening=listening, status=progress)
