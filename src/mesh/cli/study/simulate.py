"""``mesh study simulate``: simulated participants through the real study server."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import typer

import mesh
from mesh.cli.options import check_study_config, choice
from mesh.cli.options import layout as layout_option
from mesh.cli.outputs import check_database
from mesh.cli.progress import loading, progress, quiet_for
from mesh.paths import portable_path

SHIPPED_CONFIG = Path(mesh.__file__).resolve().parent / "study" / "static" / "study.toml"


def _study_agents(config: Path | None) -> list[str] | None:
    """The agents of the study config (the shipped one, then ``config`` over it), read as TOML alone; None
    when the file cannot be read (loading the config says why)."""
    try:
        raw = tomllib.loads(SHIPPED_CONFIG.read_text(encoding="utf-8"))
        if config is not None:
            raw.update(tomllib.loads(Path(config).read_text(encoding="utf-8")))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    agents = raw.get("agents")
    return [str(a) for a in agents] if isinstance(agents, list) else None


def simulate(
    participants: int = typer.Option(30, "--participants", min=1, max=2000, help="Simulated participants."),
    db: str | None = typer.Option(None, "--db", help="Database URL to fill: a new one, or one holding only "
                                  "simulated participants (default: a new database in "
                                  "$MESH_CACHE/study/simulated/, never a study's)."),
    effect: float = typer.Option(0.5, "--effect", help="Likert points (and preference bias) for the favoured agent."),
    favoured: str | None = typer.Option(None, help="The favoured agent (default: the config's first)."),
    seed: int = typer.Option(0, "--seed"),
    config: Path | None = typer.Option(None, "--config", exists=True, dir_okay=False, help="study.toml (layouts, agents)."),
    step_ms: float | None = typer.Option(None, "--step-ms", min=5.0, max=5000.0,
                                         help="Step length stored for the simulated rounds (default: the "
                                              "config's; rounds keep their step count). The simulation runs in "
                                              "lockstep, so it never changes what the bots play."),
    concurrency: int = typer.Option(10, min=1, max=100, help="Participants playing at once."),
    mode: str | None = typer.Option(None, "--mode", callback=choice("human-agent", "human-human", "mixed"), help="Override the config's mode: human-agent, human-human "
                                    "(bots paired in the lobby play together) or mixed."),
    layout: list[str] | None = typer.Option(None, "--layout", callback=layout_option(), help="Layout (name or .layout file) of the mode's "
                                            "rounds (repeatable; default: the config's)."),
    human_agent: str | None = typer.Option(None, "--human-agent", help="The agent every simulated participant "
                                           "plays (default: greedy:0.15; on the hidden-order kitchens signal:train "
                                           "as the seer, signal-cook:adaptive as the cook; on the handover kitchens "
                                           "handover:train in chef 1's seat, handover-cook:adaptive in chef 0's)."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Simulated participants through the real server protocol (bots over HTTP and WebSocket)."""
    check_study_config(config)
    agents = _study_agents(config) if favoured is not None else None
    if agents is not None and favoured not in agents:
        raise typer.BadParameter(f"'{favoured}' is not one of the study's agents ({', '.join(agents)}).",
                                 param_hint="'--favoured'")
    with loading("mesh study simulate", quiet=quiet_for(as_json)):
        from mesh.study.locations import new_simulation_db  # noqa: PLC0415  heavy: the study floor
        from mesh.study.simulate import simulate as run  # noqa: PLC0415  heavy: the server, torch
    shown = db
    if db is None:
        db = new_simulation_db(seed)
        shown = "sqlite:///" + portable_path(db.removeprefix("sqlite:///"))  # $MESH_CACHE/study/simulated/...
    check_database(db)
    with progress(f"simulating {participants} participants", quiet=quiet_for(as_json)):
        res = run(participants, db, config=str(config) if config else None, effect=effect, favoured=favoured,
                  seed=seed, step_ms=step_ms, concurrency=concurrency, mode=mode, human_agent=human_agent,
                  layouts=[str(Path(x).resolve()) if x.endswith(".layout") else x for x in layout or []])
    zero = res["zero_soup_rounds"]
    typer.echo(json.dumps(res) if as_json else
               f"{res['completed']}/{res['participants']} simulated participants completed "
               f"({res['rounds']} rounds, {zero} without a soup) in {res['seconds']} s into {shown}")
    if zero:
        first = res["zero_soup_examples"][0]
        typer.echo(f"warning: {zero} of {res['rounds']} simulated rounds served no soup (the first: "
                   f"{first['participant']} on {first['layout']}); such games give strategy fits few subtask "
                   f"events (mesh strategies fit --skip-bad-teams leaves those teams out).", err=True)
    if res["completed"] < res["participants"]:
        raise typer.Exit(1)
