"""Before a study server serves: every configured agent built and stepped once, and hashed by the
library files it was really built from (:mod:`mesh.study.agent_files`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mesh.env.features import featurize
from mesh.env.layout import layout_source
from mesh.study.agent_files import agent_hash, build_agent
from mesh.study.config import StudyConfig
from mesh.study.game import engine_for, orders_for

# "agent@layout" -> artefact hash, filled by warm_up (once per process: the server and its tests)
WARM: dict[str, str] = {}


def layout_texts(cfg: StudyConfig) -> dict[str, str]:
    """The text of every layout the config names (shipped names and .layout paths)."""
    return {name: layout_source(name) for name in {*cfg.layouts, *cfg.pair_layout_list, cfg.tutorial_layout}}


def warm_up_jobs(cfg: StudyConfig) -> list[tuple[str, str]]:
    """The (agent, layout) pairs a server builds before it serves (pair layouts as ``("", layout)``)."""
    jobs = [("", layout) for layout in (cfg.pair_layout_list if cfg.has_pair_rounds else ())]
    # each agent where it plays: the rounds' agents on the rounds' kitchens, the tutorial's on its own
    # (an agent registered for some kitchens only, as the hidden-order testbed's, is built nowhere else)
    played = {(name, layout) for layout in (cfg.layouts if cfg.has_agent_rounds else ())
              for name in (cfg.agents if cfg.has_agent_rounds else ())}
    if cfg.tutorial:
        played.add((cfg.tutorial_agent, cfg.tutorial_layout))
    return jobs + sorted(played, key=lambda j: (j[1], j[0]))


def hashes_for(cfg: StudyConfig) -> dict[str, str] | None:
    """The artefact hash of every agent ``cfg`` plays, by ``agent@layout`` (from :data:`WARM`); None while
    one of them has not been warmed up in this process (another study's warm-up does not count)."""
    keys = [f"{name}@{layout}" for name, layout in warm_up_jobs(cfg) if name]
    return {k: WARM[k] for k in keys} if all(k in WARM for k in keys) else None


def warm_up(cfg: StudyConfig, step: Callable[[str], None] | None = None) -> None:
    """Compile the engine and features and build every configured agent once, before serving.

    A missing model (say, an agent whose weights were not trained for a layout) fails here, with
    the agent's one-sentence error, rather than in a participant's round. Records each agent's
    artefact hash per layout in :data:`WARM`; ``step(what)`` is called after each of
    :func:`warm_up_jobs` (a progress display).
    """
    for name, layout in warm_up_jobs(cfg):
        eng = engine_for(layout, cfg.rules)  # compiled here, not in a game's first tick
        if not name:  # a pair layout: the engine only
            state = eng.reset(1)
            for a in range(6):
                eng.step(state, np.full((1, 2), a, np.int64), check=False)
            if step is not None:
                step(f"compiled the engine for {layout}")
            continue
        hashes = set()
        positions = [0, 1] if cfg.counterbalance_agent_index else [cfg.agent_index]
        for ai in sorted({cfg.agent_seat(layout, p) for p in positions}):  # the testbed's kitchens fix the seat
            agent, files = build_agent(name, eng.layout, seed=0)
            hashes.add(agent_hash(agent, files))
            agent.reset(eng.layout, ai)
            orders = orders_for(cfg, layout, ai)  # as in a round: the order layer and its features
            state = eng.reset(1) if orders is None else orders.reset(1)
            for _ in range(3):
                obs = featurize(eng.layout, state) if orders is None else orders.featurize(state)
                a = int(agent.act(state, obs)[0])
                joint = np.full((1, 2), 4, np.int64)
                joint[0, ai] = a
                res = (orders or eng).step(state, joint)
                agent.observe(joint, res)
                agent.beliefs()
        (h,) = hashes  # both positions load the same files
        WARM[f"{name}@{layout}"] = h
        if step is not None:
            where = sorted({str(f.parent.parent.parent) for f in files})
            step(f"built {name} for {layout} (artefacts {h}" + (f" from {', '.join(where)})" if where else ")"))
