"""Simulated participants through the real server (the load benchmark, ``mesh bench study``, is
benchmarks/study.py)."""

from __future__ import annotations

import asyncio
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
             concurrency: int = 8, human_agent: str | None = None, mode: str | None = None,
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
    test that the data do not depend on speed). ``human_agent``: what every bot plays (default: a noisy
    greedy cook, on the testbed's hidden-order kitchens :data:`mesh.study.bot.TESTBED_AGENTS` and on its
    handover kitchens :data:`mesh.study.bot.HANDOVER_AGENTS`).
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
