"""``mesh study serve``: the study server, its address bound before anything slow is loaded."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call

DB_HELP = "Database URL (default: the config's, else $MESH_CACHE/study/study.db)."


def serve(
    config: Path | None = typer.Option(None, "--config", help="study.toml (default: the shipped one)."),
    db: str | None = typer.Option(None, "--db", help=DB_HELP),
    host: str = typer.Option("127.0.0.1", help="Interface to bind (127.0.0.1 unless told otherwise)."),
    port: int = typer.Option(8000, min=0, max=65535, help="TCP port (0: any free port)."),
) -> None:
    """Run the study server (participants at /?pid=..., researchers at /admin, logging in with the admin token).

    The address is bound first, so a wrong --host or a busy --port fails at once; the URL (with the
    port that --port 0 chose) is printed on stdout once the server answers, after its agents are built.
    """
    call("mesh.cli.actions.study_serve:serve", **locals())
