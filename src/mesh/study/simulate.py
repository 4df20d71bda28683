"""Simulated participants through the real server, and the load benchmark (``mesh bench study``)."""

from __future__ import annotations

import asyncio
import contextlib
import os
import time
from typing import Any

import httpx
import numpy as np

from mesh.study.bot import AnswerModel, Bot
from mesh.study.config import load_config
from mesh.study.runner import ServerProcess


async def _run_bots(bots: list[Bot], concurrency: int, stagger_s: float = 0.0) -> list:
    sem = asyncio.Semaphore(concurrency)
    client = httpx.AsyncClient(timeout=30, limits=httpx.Limits(max_connections=concurrency + 10))
    for b in bots:
        b.client = client

    async def one(i: int, bot: Bot):
        async with sem:
            if stagger_s:
                await asyncio.sleep(stagger_s * i / max(1, len(bots)))
            return await bot.run()

    try:
        return await asyncio.gather(*(one(i, b) for i, b in enumerate(bots)))
    finally:
        await client.aclose()


def simulate(participants: int, db_url: str, *, config: str | None = None, effect: float = 0.5,
             favoured: str | None = None, seed: int = 0, step_ms: float = 10.0, round_s: float | None = None,
             concurrency: int = 8, human_agent: str = "greedy:0.15") -> dict[str, Any]:
    """Run ``participants`` bots through a server on 127.0.0.1 storing into ``db_url``.

    Rounds keep the configured number of steps (400 by default) unless ``round_s`` is given, but
    play at ``step_ms`` per step. ``favoured`` (default: the first configured agent) gets ``effect``
    extra Likert points and a preference bias (see :class:`mesh.study.bot.AnswerModel`).
    """
    cfg = load_config(config)
    steps = cfg.round_steps
    overrides: dict[str, Any] = {"step_ms": float(step_ms),
                                 "round_s": float(round_s) if round_s else steps * step_ms / 1000.0,
                                 "tutorial_s": min(cfg.tutorial_s, 2.0), "max_games": max(200, concurrency),
                                 "new_sessions_per_minute": max(cfg.new_sessions_per_minute, participants)}
    favoured = favoured or cfg.agents[0]
    label_agents = dict(zip(cfg.labels, cfg.agents, strict=True))
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    with ServerProcess(db_url, config_path=config, **overrides) as srv:
        bots = []
        for i in range(participants):
            s = int(rng.integers(1 << 30))
            model = AnswerModel(favoured=favoured, effect=effect, rng=np.random.default_rng(s))
            bots.append(Bot(srv.base, f"sim-{seed}-{i:04d}", human_agent=human_agent, seed=s, answers=model,
                            label_agents=label_agents))
        results = asyncio.run(_run_bots(bots, concurrency))
    failed = [r for r in results if not r.completed]
    return {"participants": participants, "completed": len(results) - len(failed),
            "errors": [r.error for r in failed][:5], "rounds": sum(len(r.rounds) for r in results),
            "seconds": round(time.perf_counter() - t0, 1), "db": db_url, "favoured": favoured, "effect": effect}


def bench(games: int = 50, step_ms: float = 150.0, seconds: float = 20.0, layout: str = "cramped_room",
          agent: str = "greedy", db_url: str | None = None, human_agent: str = "keys",
          nice_bots: bool = True) -> dict[str, Any]:
    """``games`` bot clients each playing one round of ``seconds`` at ``step_ms`` against one server.

    The bots run in this process (at a lower CPU priority, ``nice_bots``; the server keeps its own).
    The server measures every tick's lateness (actual minus scheduled time); the result gives its
    percentiles over all ticks of all games, and the most games that were live at once.
    """
    import tempfile

    tmp = tempfile.TemporaryDirectory(prefix="mesh-bench-")
    db_url = db_url or f"sqlite:///{tmp.name}/bench.db"
    overrides = {"step_ms": float(step_ms), "round_s": float(seconds), "tutorial": False, "layouts": [layout],
                 "agents": [agent], "labels": ["A"], "max_games": max(200, games + 10), "demographics": False,
                 "device_check": False, "new_sessions_per_minute": max(60, 2 * games)}
    t0 = time.perf_counter()
    with ServerProcess(db_url, **overrides) as srv:
        if nice_bots:
            with contextlib.suppress(OSError):
                os.nice(10)  # the load generator yields the CPU to the server under test
        srv.metrics(reset=True)
        bots = [Bot(srv.base, f"bench-{i:04d}", human_agent=human_agent, seed=i, max_stages=3)
                for i in range(games)]
        results = asyncio.run(_run_bots(bots, games, stagger_s=3.0))
        m = srv.metrics()
    tmp.cleanup()
    played = sum(1 for r in results if r.rounds)
    p99 = m.get("p99_ms", float("inf"))
    return {"games": games, "games_completed": played, "max_concurrent_games": m.get("max_concurrent_games", 0),
            "step_ms": step_ms, "seconds": seconds, "ticks": m.get("ticks", 0), "p50_lateness_ms": m.get("p50_ms"),
            "p99_lateness_ms": p99, "max_lateness_ms": m.get("max_ms"),
            "pass": bool(played == games and p99 < 20.0), "wall_s": round(time.perf_counter() - t0, 1),
            "errors": [r.error for r in results if r.error][:5]}
