"""``mesh train``: the policy library of one or every layout (BC -> IRL -> PPO), cached and resumable."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call
from mesh.cli.options import choice


def command(
    ctx: typer.Context,
    layout: list[str] | None = typer.Option(None, "--layout", help="Layout to train (repeatable)."),
    all_layouts: bool = typer.Option(False, "--all", help="All five study layouts."),
    protocol: str = typer.Option("train", callback=choice("train", "all"), help="Data protocol: train (train split) or all."),
    executor: str = typer.Option("local", help="Where jobs run: local (process pool) or ray."),
    address: str | None = typer.Option(None, help="Ray cluster address (default: start a local one)."),
    workers: int = typer.Option(1, help="Local parallel jobs (1 runs them in this process)."),
    together: int = typer.Option(1, min=1, help="PPO policies trained together in one job (the multi loop; "
                                 "1: one per job, with the default loop). Needs --eval-every 0."),
    stage: list[str] | None = typer.Option(None, "--stage", help="Only these stages: bc, irl, ppo (repeatable)."),
    strategies: bool = typer.Option(True, help="Also train the strategy policies (needs strategy assignments)."),
    baseline: bool = typer.Option(True, help="Train the PPO_BC baseline."),
    steps: int | None = typer.Option(None, help="PPO environment steps (default: per layout)."),
    strategy_steps: int | None = typer.Option(None, help="PPO steps of the strategy policies (default: --steps)."),
    n_envs: int | None = typer.Option(None, help="PPO parallel games."),
    shaping_horizon: float | None = typer.Option(None, help="Env steps over which the shaping anneals to 0."),
    ppo_set: list[str] | None = typer.Option(None, "--ppo", help="A PPOConfig field, KEY=VALUE (repeatable)."),
    seed: int = typer.Option(0, help="Random seed of every stage."),
    ppo_seed: list[int] | None = typer.Option(None, "--ppo-seed", help="PPO training seed (repeatable; default "
                                              "--seed). Seed s > 0 saves baseline-s<s>, strategy_<k>-s<s>."),
    eval_games: int = typer.Option(100, help="h_proxy games per position after PPO (0: none)."),
    eval_every: int = typer.Option(500_000, help="Env steps between h_proxy checks during PPO (0: none)."),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
    progress: bool = typer.Option(True, help="Show progress bars (stderr)."),
    figure: Path | None = typer.Option(None, help="Also draw the learning curves (soups vs env steps) here."),
    out: Path | None = typer.Option(None, "--out", help="Write new artefacts under DIR/<protocol>/<layout>/ "
                                    "(default: the cache, $MESH_CACHE/library; the shipped library is reused "
                                    "either way)."),
    into_package: bool = typer.Option(False, "--into-package", help="Write new artefacts into the installed "
                                      "package's library (src/mesh/pretrained), replacing shipped files."),
) -> None:
    """Train BC, IRL and PPO (baseline and strategies) for the layouts; finished steps are skipped."""
    call("mesh.cli.actions.train:command", **locals())
