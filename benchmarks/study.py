"""The study server under load: N bot games on loopback, p99 step lateness (goal: < 20 ms for 50).

Bot clients each play one round against one real server (``mesh study serve`` in a subprocess),
in phases; with ``--exports`` a second phase of each size downloads the export during the games.
The server measures every tick's lateness (actual minus scheduled time).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import tempfile
import time
from typing import Any

import typer

from mesh.errors import MeshError


async def _exports(base: str, token: str, n: int, start_s: float, every_s: float) -> list[float]:
    """``n`` downloads of /admin/export.zip during the games; each one's wall time (s)."""
    import httpx  # noqa: PLC0415  heavy: `mesh bench study --help` reads only main's signature

    took = []
    async with httpx.AsyncClient(timeout=300) as client:
        await asyncio.sleep(start_s)
        for _ in range(n):
            t = time.perf_counter()
            r = await client.get(base + "/admin/export.zip", headers={"Authorization": f"Bearer {token}"})
            r.raise_for_status()
            took.append(round(time.perf_counter() - t, 2))
            await asyncio.sleep(every_s)
    return took


def _phase(srv, games: int, seconds: float, exports: int, tag: str, human_agent: str,
           pairs: bool = False) -> dict:
    from mesh.study.bot import Bot  # noqa: PLC0415  heavy: `mesh bench study --help` reads only main's signature
    from mesh.study.simulate import _run_bots  # noqa: PLC0415  heavy: `mesh bench study --help` reads only main's signature

    srv.metrics(reset=True)
    per_game = 2 if pairs else 1
    bots = [Bot(srv.base, f"bench-{tag}-{i:04d}", human_agent=human_agent, seed=i, max_stages=3)
            for i in range(games * per_game)]
    stagger = 3.0

    async def run():
        jobs = [_run_bots(bots, len(bots), stagger_s=stagger)]
        if exports:
            jobs.append(_exports(srv.base, srv.admin_token, exports, stagger + 1.0, seconds / (exports + 1)))
        return await asyncio.gather(*jobs)

    out = asyncio.run(run())
    results, took = out[0], (out[1] if exports else [])
    m = srv.metrics()
    played = sum(1 for r in results if r.rounds) // per_game
    return {"games": games, "exports": exports, "export_s": took, "games_completed": played,
            "max_concurrent_games": m.get("max_concurrent_games", 0), "ticks": m.get("ticks", 0),
            "p50_lateness_ms": m.get("p50_ms"), "p99_lateness_ms": m.get("p99_ms", float("inf")),
            "max_lateness_ms": m.get("max_ms"), "errors": [r.error for r in results if r.error][:5]}


def bench(games: int | list[int] = 50, step_ms: float = 150.0, seconds: float = 20.0, layout: str = "cramped_room",
          agents: tuple[str, ...] | list[str] = ("mesh", "baseline"), exports: int = 0, db_url: str | None = None,
          human_agent: str = "keys", nice_bots: bool = True, mode: str = "human-agent") -> dict[str, Any]:
    """Bot clients each playing one round of ``seconds`` at ``step_ms`` against one server, in phases.

    One phase per entry of ``games`` (that many concurrent games; half meet each of two agents, as
    the counterbalancing alternates them), and with ``exports`` > 0 a second phase of the same size
    during which the export is downloaded ``exports`` times, side by side on the same server. The
    bots run in this process (at a lower CPU priority, ``nice_bots``). The server measures every
    tick's lateness (actual minus scheduled time); each phase reports its percentiles over all ticks
    of all its games and the most games that were live at once.

    ``mode="human-human"``: each game is a pair of bots, paired in the lobby, playing together (no
    agent); ``games`` counts pairs.
    """
    from mesh.study.runner import ServerProcess  # noqa: PLC0415  heavy: `mesh bench study --help` reads only main's signature

    sizes = [games] if isinstance(games, int) else list(games)
    agents = list(agents)
    tmp = tempfile.TemporaryDirectory(prefix="mesh-bench-")
    db_url = db_url or f"sqlite:///{tmp.name}/bench.db"
    overrides = {"step_ms": float(step_ms), "round_s": float(seconds), "tutorial": False, "layouts": [layout],
                 "agents": agents, "labels": [chr(65 + i) for i in range(len(agents))],
                 "max_games": max(200, max(sizes) + 10), "demographics": False, "device_check": False,
                 "new_sessions_per_minute": max(60, 4 * sum(sizes)),
                 "new_sessions_per_client_per_minute": max(60, 4 * sum(sizes))}
    pairs = mode == "human-human"
    if pairs:
        overrides.update(mode=mode, pair_layouts=[layout], agents=["greedy"], labels=["A"])
        agents = ["human"]
    t0 = time.perf_counter()
    phases = []
    with ServerProcess(db_url, **overrides) as srv:
        if nice_bots:
            with contextlib.suppress(OSError):
                os.nice(10)  # the load generator yields the CPU to the server under test
        for k, n in enumerate(sizes):
            phases.append(_phase(srv, n, seconds, 0, f"{k}a", human_agent, pairs))
            if exports:
                phases.append(_phase(srv, n, seconds, exports, f"{k}b", human_agent, pairs))
    tmp.cleanup()
    first = phases[0]
    return {**first, "mode": mode, "agents": agents, "layout": layout, "step_ms": step_ms, "seconds": seconds, "phases": phases,
            "goal_p99_under_20ms": bool(first["games_completed"] == first["games"] and first["p99_lateness_ms"] < 20.0),
            "load_avg_1m": round(os.getloadavg()[0], 2), "cpus": os.cpu_count(),
            "wall_s": round(time.perf_counter() - t0, 1)}


def main(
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
    from mesh.cli.progress import progress, quiet_for  # noqa: PLC0415  heavy: `mesh bench study --help` reads only main's signature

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
