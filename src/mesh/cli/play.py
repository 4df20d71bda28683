"""``mesh play``: a local page where a person plays with an agent (or watches two), on 127.0.0.1 only."""

from __future__ import annotations

import sys
import webbrowser

import typer

from mesh.cli.agent_names import HIDDEN_LAYOUTS, check
from mesh.cli.options import layout as layout_option
from mesh.cli.progress import loading
from mesh.layout_names import STUDY_LAYOUTS

AGENTS = ("gt-adapt", "mesh-adapt", "mesh", "baseline", "gt_generalist", "bc_all", "greedy", "random")
PARTNERS = ("gt:cook4", "gt:server4", "bc_all", "h_proxy", "baseline", "greedy")


def _belief_names(agent: str, layout: str) -> list[str] | None:
    """The ground-truth agents' belief is over the pool's classes (cook, server); others: ``strategy k``."""
    if not agent.startswith("gt"):
        return None
    from mesh.cli.watch import pool_names  # noqa: PLC0415  heavy: the pool's manifest, when a round starts

    return pool_names(layout)[0]


def command(
    port: int = typer.Option(8765, "--port", min=0, max=65535, help="TCP port on 127.0.0.1 (0: any free port)."),
    agent: list[str] | None = typer.Option(None, "--agent", help=f"An agent the page offers (repeatable; default "
                                           f"{', '.join(AGENTS)})."),
    partner: list[str] | None = typer.Option(None, "--partner", help="An agent the page offers as the other chef, to "
                                             f"watch two agents (repeatable; default {', '.join(PARTNERS)})."),
    layout: list[str] | None = typer.Option(None, "--layout", callback=layout_option(), help="A kitchen the page "
                                            "offers (repeatable; default the five study layouts)."),
    seconds: float = typer.Option(60.0, "--seconds", min=1.0, max=3600.0, help="Length of a round."),
    step_ms: float = typer.Option(150.0, "--step-ms", min=50.0, max=2000.0, help="Milliseconds per step (the study's 150)."),
    open_page: bool = typer.Option(False, "--open", help="Open the page in the default browser."),
) -> None:
    """Play Overcooked with an agent in the browser (arrow keys and Space), or watch two agents, and see the
    score and the agent's belief live. Serves on 127.0.0.1 only; the URL is printed once the page answers."""
    layouts = tuple(dict.fromkeys(layout or STUDY_LAYOUTS))
    hidden = [lay for lay in layouts if lay in HIDDEN_LAYOUTS]
    if hidden:
        raise typer.BadParameter(f"mesh play does not offer the testbed's kitchens ({hidden[0]}); watch them with "
                                 f"`mesh watch --layout {hidden[0]} ...`, or play them in a study "
                                 "(`mesh study serve`).", param_hint="'--layout'")
    agents = tuple(dict.fromkeys(agent or AGENTS))
    partners = tuple(dict.fromkeys(partner or PARTNERS))
    for lay in layouts:
        for name in agents:
            check(name, "--agent", lay)
        for name in partners:
            check(name, "--partner", lay)
    with loading("mesh play"):
        import uvicorn  # noqa: PLC0415  heavy: the web server

        from mesh.study.play_server import PlayChoices, create_play_app  # noqa: PLC0415  heavy: Starlette, the engine
        from mesh.study.sockets import bind_socket, socket_url  # noqa: PLC0415  the study's socket (no torch: the
        # agents load behind the printed URL)
    sock = bind_socket("127.0.0.1", port)  # a busy port: one sentence, before anything slow
    choices = PlayChoices(layouts, agents, partners, seconds=seconds, step_ms=step_ms,
                          belief_names=_belief_names)
    n_steps = max(1, round(seconds * 1000.0 / step_ms))

    def load_rounds():  # noqa: ANN202 - a mesh.study.play.PlayRounds, loaded once the page answers
        from mesh.study.play import PlayRounds  # noqa: PLC0415  heavy: torch, the agents

        rounds = PlayRounds(step_ms / 1000.0, n_steps)
        rounds.warm_up(layouts[0], agents[0])
        typer.echo(f"mesh play: agents ready ({agents[0]} on {layouts[0]} warmed up)", err=True)
        return rounds

    class Server(uvicorn.Server):
        async def startup(self, sockets=None):  # noqa: ANN001, ANN202
            await super().startup(sockets=sockets)
            if self.started:
                url = socket_url(sock)
                typer.echo(f"mesh play: serving on {url} (Ctrl+C stops)")
                sys.stdout.flush()
                if open_page:
                    webbrowser.open(url)

    app = create_play_app(choices, load_rounds)
    config = uvicorn.Config(app, log_level="warning", ws_max_size=4096, access_log=False, server_header=False,
                            lifespan="on")
    with sock:
        Server(config).run(sockets=[sock])
