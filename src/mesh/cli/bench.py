"""``mesh bench``: benchmarks, each printed as ratios measured side by side in one run."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call
from mesh.cli.options import choice

app = typer.Typer(no_args_is_help=True)


@app.command()
def engine(
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON only."),
    quick: bool = typer.Option(False, "--quick", help="Short timings (about 45 s in all)."),
    jaxmarl_python: Path | None = typer.Option(
        None, help="Python of a virtualenv with jaxmarl (default: the cache's bench-venv if it exists)."),
    install_jaxmarl: bool = typer.Option(False, help="First create the cache's bench-venv with jaxmarl."),
    overcooked_ai: bool = typer.Option(True, help="Time overcooked-ai 1.1.0 (fetched into the cache)."),
    jaxmarl: bool = typer.Option(True, help="Time JaxMARL's Overcooked when its virtualenv exists."),
    layout: list[str] | None = typer.Option(None, help="Only these layouts (repeatable)."),
    seconds: float | None = typer.Option(None, min=0.01, help="Seconds per timed case (overrides --quick's)."),
) -> None:
    """This engine's batched step + observation against overcooked-ai and JaxMARL, side by side."""
    call("mesh.cli.actions.bench:engine", **locals())


@app.command()
def train(
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON only."),
    quick: bool = typer.Option(False, "--quick", help="Short timing (within about 45 s)."),
    layout: str = typer.Option("cramped_room", help="Layout to train on."),
    n_envs: int | None = typer.Option(None, min=1, help="Parallel games (default: the pipeline's)."),
    threads: int | None = typer.Option(None, min=1, help="Torch threads (default: the pipeline's)."),
    population: int | None = typer.Option(None, "--population", min=1, help="Instead: K policies one at a time "
                                          "(fast and overlap loops) against the same K trained together (multi)."),
) -> None:
    """PPO environment steps per second end to end (rollouts and updates), of the loops side by side."""
    call("mesh.cli.actions.bench:train", **locals())


@app.command()
def study(
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON only."),
    games: list[int] = typer.Option([50], "--games", min=1, help="Concurrent bot games (repeat for several phases)."),
    agent: list[str] = typer.Option(["mesh", "baseline"], "--agent", help="Agents the bots meet (repeatable)."),
    exports: int = typer.Option(0, "--exports", min=0, help="Also run each size while downloading the export this often."),
    step_ms: float = typer.Option(150.0, min=1.0, help="Step length (ms)."),
    seconds: float = typer.Option(20.0, min=0.5, help="Length of each bot's round (s)."),
    layout: str = typer.Option("cramped_room", help="Layout the bots play."),
    mode: str = typer.Option("human-agent", "--mode", help="human-agent (a bot with an agent per game) or "
                             "human-human (two bots paired in the lobby per game; --games counts pairs)."),
) -> None:
    """The study server under load: N bot games on loopback, p99 step lateness (goal: < 20 ms for 50)."""
    call("mesh.cli.actions.bench:study", **locals())


@app.command()
def evaluate(
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON only."),
    quick: bool = typer.Option(False, "--quick", help="Fewer steps and games."),
    protocol: str = typer.Option("train", callback=choice("train", "all"),
                                  help="Which library the experts and agents come from: train or all."),
) -> None:
    """MoE action-selection cost (K = 4 experts, 1 to 256 games) and the evaluation workload's wall time."""
    call("mesh.cli.actions.bench:evaluate", **locals())
