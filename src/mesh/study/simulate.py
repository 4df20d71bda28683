"""Simulated participants through the real server, and the load benchmark (``mesh bench study``)."""

from __future__ import annotations

import asyncio
import contextlib
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import sqlalchemy as sa

from mesh.study.bot import AnswerModel, Bot, Turns
from mesh.study.config import load_config
from mesh.study.design import condition_for, labels_for
from mesh.study.errors import StudyDBError
from mesh.study.runner import ServerProcess
from mesh.study.schema import open_engine
from mesh.study.schema import participants as participants_table

TUTORIAL_STEPS = 200  # a simulated tutorial ends at its first soup or after this many steps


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


def _label_resolver(srv: ServerProcess, cfg):  # noqa: ANN001
    """The {label: agent} map of a simulated participant, from its counterbalancing slot (admin view)."""
    async def resolve(pid: str) -> dict[str, str]:
        async with httpx.AsyncClient(timeout=30) as client:
            r = await client.get(srv.base + "/admin/progress.json",
                                 headers={"Authorization": f"Bearer {srv.admin_token}"})
            r.raise_for_status()
        slot = next(p["number"] for p in r.json()["participants"] if p["pid"] == pid)
        return {lab: agent for agent, lab in labels_for(cfg, condition_for(cfg, slot)).items()}

    return resolve


def simulate(participants: int, db_url: str, *, config: str | None = None, effect: float = 0.5,
             favoured: str | None = None, seed: int = 0, step_ms: float | None = None, round_s: float | None = None,
             concurrency: int = 8, human_agent: str = "greedy:0.15", mode: str | None = None,
             layouts: list[str] | None = None, jitter_s: float = 0.0) -> dict[str, Any]:
    """Run ``participants`` bots through a lockstep server on 127.0.0.1 storing into ``db_url``.

    The server runs in lockstep (``lockstep = true``): each game steps as soon as its bots have sent
    their step, and every stored time is simulated time, so the database and its export depend on
    ``seed`` alone, not on the machine's speed or load. Bots play in waves of ``concurrency``; in
    each wave they open their sessions and join the lobby in a fixed order (:class:`Turns`).
    Rounds keep the configured number of steps unless ``round_s`` is given; ``step_ms`` (default:
    the config's) is the step length stored and used by the fluency measures. The bots'
    participants are flagged ``simulated`` in the database. ``favoured`` (default: the first
    configured agent) gets ``effect`` extra Likert points and a preference bias (see
    :class:`mesh.study.bot.AnswerModel`). ``mode`` overrides the config's (``human-human``: bots
    are paired in the lobby and play together); ``layouts`` (names or .layout paths) replace the
    layouts of that mode's rounds. The result counts the rounds in which no soup was served
    (``zero_soup_rounds``). ``jitter_s`` pauses every bot message at random up to that long (the
    test that the data do not depend on speed).
    """
    extra: dict[str, Any] = {}
    if mode is not None:
        extra["mode"] = mode
    if layouts:
        base = load_config(config, **extra)
        extra["pair_layouts" if base.mode == "human-human" else "layouts"] = list(layouts)
    cfg = load_config(config, **extra)
    if cfg.has_pair_rounds:
        # an odd one out waits at most this long in the lobby (the only wall-clock wait left)
        extra["lobby_timeout_s"] = min(cfg.lobby_timeout_s, 60.0)
        concurrency = max(2, concurrency - concurrency % 2)  # waves of whole pairs
    step_ms = float(step_ms or cfg.step_ms)
    steps = cfg.round_steps
    overrides: dict[str, Any] = {"step_ms": step_ms, "lockstep": True, "completion_code": f"SIM{seed}",
                                 "round_s": float(round_s) if round_s else steps * step_ms / 1000.0,
                                 "tutorial_s": TUTORIAL_STEPS * step_ms / 1000.0, "max_games": max(200, concurrency),
                                 "new_sessions_per_minute": max(cfg.new_sessions_per_minute, participants),
                                 # every bot comes from 127.0.0.1: one client
                                 "new_sessions_per_client_per_minute": max(cfg.new_sessions_per_client_per_minute,
                                                                           participants), **extra}
    favoured = favoured or cfg.agents[0]
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    pids = [f"sim-{seed}-{i:04d}" for i in range(participants)]
    check_simulation_db(db_url, pids)
    results = []
    try:
        with ServerProcess(db_url, config_path=config, **overrides) as srv:
            resolve = _label_resolver(srv, cfg)
            bots = []
            for pid in pids:
                s = int(rng.integers(1 << 30))
                model = AnswerModel(favoured=favoured, effect=effect, rng=np.random.default_rng(s))
                bots.append(Bot(srv.base, pid, human_agent=human_agent, seed=s, answers=model,
                                label_resolver=resolve, jitter_s=jitter_s))
            for start in range(0, participants, concurrency):
                wave = bots[start:start + concurrency]
                turns = Turns(len(wave))
                for i, bot in enumerate(wave):
                    bot.turns, bot.index = turns, i
                results += asyncio.run(_run_bots(wave, len(wave)))
    finally:
        mark_simulated(db_url, pids)
    failed = [r for r in results if not r.completed]
    zero = [{"participant": r.pid, "layout": rd["layout"], "kind": rd["kind"]}
            for r in results for rd in r.rounds if rd.get("soups", 0) == 0]
    return {"participants": participants, "completed": len(results) - len(failed),
            "errors": [r.error for r in failed][:5], "rounds": sum(len(r.rounds) for r in results),
            "zero_soup_rounds": len(zero), "zero_soup_examples": zero[:5],
            "seconds": round(time.perf_counter() - t0, 1), "db": db_url, "favoured": favoured, "effect": effect,
            "step_ms": step_ms, "lockstep": True}


def check_simulation_db(db_url: str, pids: list[str]) -> None:
    """Refuse a database a simulation must not fill: one with participants who are not simulated
    (a study's), or with simulated participants of these very ids (the same seed ran there)."""
    u = sa.engine.make_url(db_url)
    if u.get_backend_name() == "sqlite" and u.database and not Path(u.database).is_file():
        return  # a new file
    eng = open_engine(db_url)
    try:
        with eng.connect() as c:
            people = c.execute(sa.select(sa.func.count()).select_from(participants_table)
                               .where(participants_table.c.simulated.is_(False))).scalar_one()
            same = c.execute(sa.select(sa.func.count()).select_from(participants_table)
                             .where(participants_table.c.pid.in_(pids))).scalar_one()
    finally:
        eng.dispose()
    if people:
        raise StudyDBError(f"the database '{db_url}' holds {people} participant(s) who are not simulated (a "
                           f"study's data); simulate into another database (--db, or none for a new one).")
    if same:
        raise StudyDBError(f"the database '{db_url}' already holds the simulated participants of this seed; "
                           f"use a new database (--db, or none for a new one) or another --seed.")


def mark_simulated(db_url: str, pids: list[str]) -> int:
    """Flag the participants ``pids`` of a study database as simulated; returns how many were found."""
    eng = open_engine(db_url)
    try:
        with eng.begin() as c:
            res = c.execute(participants_table.update().where(participants_table.c.pid.in_(pids))
                            .values(simulated=True))
        return int(res.rowcount)
    finally:
        eng.dispose()


async def _exports(base: str, token: str, n: int, start_s: float, every_s: float) -> list[float]:
    """``n`` downloads of /admin/export.zip during the games; each one's wall time (s)."""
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


def _phase(srv: ServerProcess, games: int, seconds: float, exports: int, tag: str, human_agent: str,
           pairs: bool = False) -> dict:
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
