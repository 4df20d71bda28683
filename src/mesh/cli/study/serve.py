"""``mesh study serve``: the study server, its address bound before anything slow is loaded."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from mesh.cli.options import check_study_config
from mesh.cli.outputs import check_database
from mesh.cli.progress import loading, progress

DB_HELP = "Database URL (default: the config's, else $MESH_CACHE/study/study.db)."


def serve(
    config: Path | None = typer.Option(None, "--config", exists=True, dir_okay=False, help="study.toml (default: the shipped one)."),
    db: str | None = typer.Option(None, "--db", help=DB_HELP),
    host: str = typer.Option("127.0.0.1", help="Interface to bind (127.0.0.1 unless told otherwise)."),
    port: int = typer.Option(8000, min=0, max=65535, help="TCP port (0: any free port)."),
) -> None:
    """Run the study server (participants at /?pid=..., researchers at /admin, logging in with the admin token).

    The address is bound first, so a wrong --host or a busy --port fails at once; the URL (with the
    port that --port 0 chose) is printed on stdout once the server answers, after its agents are built.
    """
    check_study_config(config)  # its agents and layouts, before anything slow
    with loading("mesh study serve"):
        from mesh.study.runner import bind_socket, socket_url  # noqa: PLC0415  heavy: the study floor
    sock = bind_socket(host, port)  # a wrong host or a busy port: one sentence, before anything slow
    with sock:
        with progress("reading the study's configuration and opening its database"):
            from mesh.study import config as study_config  # noqa: PLC0415  heavy: the study floor
            from mesh.study.admin_auth import check_admin_token  # noqa: PLC0415  heavy: as above
            from mesh.study.locations import default_study_db  # noqa: PLC0415  heavy: as above
            from mesh.study.schema import open_engine  # noqa: PLC0415  heavy: SQLAlchemy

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
            from mesh.study.serving import serve_on  # noqa: PLC0415  heavy: agents, torch, Starlette: after the bind
        serve_on(sock, cfg, url, on_listening=listening, status=progress)
