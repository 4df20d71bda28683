"""``mesh study simulate``: simulated participants through the real study server."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call


def simulate(
    participants: int = typer.Option(30, "--participants", min=1, max=2000, help="Simulated participants."),
    db: str | None = typer.Option(None, "--db", help="Database URL to fill: a new one, or one holding only "
                                  "simulated participants (default: a new database in "
                                  "$MESH_CACHE/study/simulated/, never a study's)."),
    effect: float = typer.Option(0.5, "--effect", help="Likert points (and preference bias) for the favoured agent."),
    favoured: str | None = typer.Option(None, help="The favoured agent (default: the config's first)."),
    seed: int = typer.Option(0, "--seed"),
    config: Path | None = typer.Option(None, "--config", help="study.toml (layouts, agents)."),
    step_ms: float | None = typer.Option(None, "--step-ms", min=5.0, max=5000.0,
                                         help="Step length stored for the simulated rounds (default: the "
                                              "config's; rounds keep their step count). The simulation runs in "
                                              "lockstep, so it never changes what the bots play."),
    concurrency: int = typer.Option(10, min=1, max=100, help="Participants playing at once."),
    mode: str | None = typer.Option(None, "--mode", help="Override the config's mode: human-agent, human-human "
                                    "(bots paired in the lobby play together) or mixed."),
    layout: list[str] | None = typer.Option(None, "--layout", help="Layout (name or .layout file) of the mode's "
                                            "rounds (repeatable; default: the config's)."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Simulated participants through the real server protocol (bots over HTTP and WebSocket)."""
    call("mesh.cli.actions.study_simulate:simulate", **locals())
