"""What the ``mesh bench`` commands do once they run (their options: :mod:`mesh.cli.bench`)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from mesh.cli.progress import progress, quiet_for
from mesh.env.bench import install_jaxmarl_venv, run_engine_bench
from mesh.errors import MeshError
from mesh.evaluate.bench import agent_step_cost, harness_time, moe_step_cost
from mesh.experiments.ground_truth.agents import GENERALIST
from mesh.learn.bench import run_population_bench, run_train_bench
from mesh.policies import artifacts
from mesh.study.simulate import bench


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v / 1e6:.2f}M" if v >= 1e6 else f"{v / 1e3:.1f}k" if v >= 1e3 else f"{v:.0f}"


def _print_engine_table(rep: dict) -> None:
    big, jb = rep["batch"]["vs_overcooked_ai"], rep["batch"]["vs_jaxmarl"]
    table = Table(title="Steps per second (games x steps, both players observed each step)")
    cols = ("layout", f"mesh\nfeat\nb{big}", "oc-ai\nfeat\nb1", "x\noc-ai", f"mesh\nlossless\nb{jb}",
            f"mesh\nfeat\nb{jb}", f"jaxmarl\nstep\nb{jb}", "x\njaxmarl")
    for col in cols:
        table.add_column(col, justify="left" if col == "layout" else "right", no_wrap=True)
    for name, row in rep["layouts"].items():
        mine = row["mesh"]
        oc = row.get("overcooked_ai", {})
        jm = row.get("jaxmarl", {})
        r_oc, r_jm = row["speedup_vs_overcooked_ai"], row["speedup_vs_jaxmarl"]
        table.add_row(name, _fmt(mine[f"step_featurize_b{big}"]), _fmt(oc.get("step_featurize_b1")),
                      f"{r_oc:.0f}" if r_oc else "-", _fmt(mine[f"step_lossless_b{jb}"]),
                      _fmt(mine[f"step_featurize_b{jb}"]), _fmt(jm.get(f"step_b{jb}")),
                      f"{r_jm:.1f}" if r_jm else "-")
    console = Console(width=max(Console().width, 110))
    console.print(table)
    console.print("feat = step + featurize (96 features); lossless = step + lossless grid; x = speed-up; "
                  "x jaxmarl uses lossless")
    for key in ("speedup_vs_overcooked_ai", "speedup_vs_jaxmarl", "speedup_vs_jaxmarl_featurize"):
        v = rep[key]
        console.print(f"{key}: {'null' if v is None else f'{v:.1f}'}")
    for ref, info in rep["references"].items():
        if info["status"] != "ok":
            console.print(f"{ref}: {info['status']}" + (f" ({info['reason']})" if "reason" in info else ""))
    console.print(f"took {rep['durations_s']['total']:.1f} s")


def engine(as_json: bool, quick: bool, jaxmarl_python: Path | None, install_jaxmarl: bool,
           overcooked_ai: bool, jaxmarl: bool, layout: list[str] | None, seconds: float | None) -> None:
    """The work of ``mesh bench engine`` (its options: :mod:`mesh.cli.bench`)."""
    quiet = quiet_for(as_json)
    with progress("timing the engine against overcooked-ai and JaxMARL", quiet=quiet):
        if install_jaxmarl:
            install_jaxmarl_venv()
        rep = run_engine_bench(quick=quick, overcooked_ai=overcooked_ai, jaxmarl=jaxmarl,
                               jaxmarl_python=jaxmarl_python, layouts=layout or None, seconds=seconds)
    if as_json:
        typer.echo(json.dumps(rep, indent=2))
    else:
        _print_engine_table(rep)


def _timed(label: str, as_json: bool, measure: Callable[[], dict]) -> dict | None:
    """Run ``measure`` behind a progress line; with ``--json`` print its report and return None."""
    with progress(label, quiet=quiet_for(as_json)):
        rep = measure()
    if as_json:
        typer.echo(json.dumps(rep, indent=2))
        return None
    return rep


def train(as_json: bool, quick: bool, layout: str, n_envs: int | None, threads: int | None,
          population: int | None) -> None:
    """The work of ``mesh bench train`` (its options: :mod:`mesh.cli.bench`)."""
    if population:
        _population_bench(population, quick, layout, n_envs, as_json)
        return
    rep = _timed(f"timing PPO training on {layout}", as_json,
                 lambda: run_train_bench(quick=quick, layout=layout, n_envs=n_envs, threads=threads))
    if rep is None:
        return
    typer.echo(f"PPO on {rep['layout']} with {rep['partner']}, {rep['n_envs']} games, load "
               f"{rep['machine']['load_avg_1m']}, VecEnv alone {rep['env_only_steps_per_s']:,.0f} steps/s:")
    for loop, r in rep["loops"].items():
        roll = (f"rollouts {r['rollout_steps_per_s']:,.0f}/s, {r['rollout_share']:.0%} of the time"
                if r["rollout_steps_per_s"] else f"waiting for the rollout worker {r['rollout_share']:.0%} of the time")
        helped = (f", {r['critic_parts_in_worker']:.0%} of critic gradients in the worker"
                  if "critic_parts_in_worker" in r else "")
        typer.echo(f"  {loop}: {r['env_steps_per_s']:,.0f} env steps/s end to end ({roll}; updates "
                   f"{r['update_samples_per_s']:,.0f} samples/s{helped})")
    ratios = ", ".join(f"{loop} / sb3 {x:.2f}x" for loop, x in rep["speedup"].items())
    typer.echo(f"  {ratios} ({rep['training_default']} is what mesh train runs); took {rep['total_s']:.0f} s")


def _population_bench(k: int, quick: bool, layout: str, n_envs: int | None, as_json: bool) -> None:
    rep = _timed(f"timing {k} PPO policies one at a time and together on {layout}", as_json,
                 lambda: run_population_bench(k, quick=quick, layout=layout, n_envs=n_envs))
    if rep is None:
        return
    typer.echo(f"{k} PPO policies on {rep['layout']}, {rep['n_envs']} games each, {rep['timed_env_steps']:,} env steps "
               f"per arm, load {rep['load_avg_1m_start']} at the start, {rep['load_avg_1m']} at the end:")
    for name, v in rep["env_steps_per_s"].items():
        what = ("together (multi loop, one process)" if name == "together" else
                f"together, split over {name.split('_')[1][:-4]} processes" if name.startswith("together_")
                else f"one at a time ({name} loop)")
        typer.echo(f"  {what}: {v:,.0f} env steps/s")
    ratios = ", ".join(f"{loop} one at a time / together {x:.2f}x" for loop, x in rep["speedup"].items())
    typer.echo(f"  wall {ratios} (rollouts {rep['rollout_speedup']:.2f}x, updates {rep['update_speedup']:.2f}x "
               f"vs fast)")
    if rep["speedup_split"]:
        typer.echo("  split over processes: " + ", ".join(f"{loop} one at a time / split {x:.2f}x"
                                                         for loop, x in rep["speedup_split"].items()))
    typer.echo(f"  took {rep['total_s']:.0f} s")


def study(as_json: bool, games: list[int], agent: list[str], exports: int, step_ms: float, seconds: float,
          layout: str, mode: str) -> None:
    """The work of ``mesh bench study`` (its options: :mod:`mesh.cli.bench`)."""
    if mode not in ("human-agent", "human-human"):
        raise MeshError(f"--mode must be human-agent or human-human, got '{mode}'.")
    with progress(f"timing the study server with {', '.join(map(str, games))} bot games", quiet=quiet_for(as_json)):
        rep = bench(games=games, step_ms=step_ms, seconds=seconds, layout=layout, agents=agent, exports=exports,
                    mode=mode)
    if as_json:
        typer.echo(json.dumps(rep, indent=2))
        return
    for ph in rep["phases"]:
        extra = f", {ph['exports']} exports ({', '.join(f'{t:g}' for t in ph['export_s'])} s)" if ph["exports"] else ""
        what = "pairs (human-human)" if rep["mode"] == "human-human" else f"games ({', '.join(rep['agents'])})"
        typer.echo(f"{ph['games_completed']}/{ph['games']} {what} at {step_ms:g} ms "
                   f"steps{extra}: p99 lateness {ph['p99_lateness_ms']:.1f} ms (p50 {ph['p50_lateness_ms']:.1f}, "
                   f"max {ph['max_lateness_ms']:.1f})")
    for quiet, busy in zip(rep["phases"], rep["phases"][1:], strict=False):
        if quiet["games"] == busy["games"] and not quiet["exports"] and busy["exports"] and quiet["p99_lateness_ms"]:
            typer.echo(f"{busy['games']} games: p99 lateness with exports / without = "
                       f"{busy['p99_lateness_ms'] / quiet['p99_lateness_ms']:.2f}x")
    typer.echo(f"load {rep['load_avg_1m']} on {rep['cpus']} cores; took {rep['wall_s']:.0f} s")


def evaluate(as_json: bool, quick: bool, protocol: str) -> None:
    """The work of ``mesh bench evaluate`` (its options: :mod:`mesh.cli.bench`)."""
    steps = 50 if quick else 200
    with progress("timing the MoE's action selection", total=3 if quick else 4, quiet=quiet_for(as_json)) as step:
        rep = {"moe": moe_step_cost(k=4, batches=(1, 16, 256), steps=steps, protocol=protocol)}
        rep["moe_ms_per_step_one_game"] = rep["moe"]["rows"][0]["ms_per_step"]
        step(description="timing MESH-Bayes's action selection")
        rep["moe_bayes"] = moe_step_cost(k=4, batches=(1, 16, 256), steps=steps, protocol=protocol, belief="likelihood")
        rep["moe_bayes_ms_per_step_one_game"] = rep["moe_bayes"]["rows"][0]["ms_per_step"]
        step(description="timing MESH-adapt's action selection")
        # MESH-adapt at its most expensive: forced coordination (K = 4), rule mix (all 5 policies + 4 BC models)
        rep["adapt"] = agent_step_cost("mesh-adapt", "forced_coordination", steps=steps,
                                       protocol=protocol, rule="mix", response=[[1, 2, 3, 4], [1, 2, 3, 4]])
        rep["adapt_ms_per_step_one_game"] = rep["adapt"]["rows"][0]["ms_per_step"]
        # gt-adapt under rule mix (every response and the generalist, and every class's training partners as
        # its human models), where a ground-truth pool is shipped

        if protocol == "train" and artifacts.artifact_path("train", "cramped_room", GENERALIST).exists():
            step(0, description="timing gt-adapt's action selection")
            rep["gt_adapt"] = agent_step_cost("gt-adapt", "cramped_room", steps=steps, protocol=protocol, rule="mix")
            rep["gt_adapt_ms_per_step_one_game"] = rep["gt_adapt"]["rows"][0]["ms_per_step"]
        step(description=None if quick else "timing the evaluation workload (100 games)")
        if not quick:
            rep["harness"] = harness_time(games=100, protocol=protocol)
            rep["harness_seconds"] = rep["harness"]["seconds"]
            step()
    typer.echo(json.dumps(rep, indent=2) if as_json else json.dumps(rep, indent=1))
