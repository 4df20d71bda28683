"""Before a study server serves: every configured agent built and stepped once, its artefacts hashed."""

from __future__ import annotations

import hashlib

import numpy as np

from mesh.agents import make_agent
from mesh.env.features import featurize
from mesh.env.layout import layout_source
from mesh.policies import artifacts
from mesh.study.config import StudyConfig
from mesh.study.game import engine_for

# "agent@layout" -> artefact hash, filled by warm_up (once per process: the server and its tests)
WARM: dict[str, str] = {}


def layout_texts(cfg: StudyConfig) -> dict[str, str]:
    """The text of every layout the config names (shipped names and .layout paths)."""
    return {name: layout_source(name) for name in {*cfg.layouts, *cfg.pair_layout_list, cfg.tutorial_layout}}


def agent_hash(agent, layout: str) -> str:  # noqa: ANN001
    """A fingerprint of the trained artefacts an agent was built from ("builtin" for scripted agents).

    Library agents (``mesh``, ``baseline``, ...) read their layout's artefact folder; its files' names
    and bytes are hashed (SHA-256, first 16 hex digits).
    """
    if type(agent).__module__ in ("mesh.env.agent", "mesh.agents.scripted"):
        return "builtin"
    folder = artifacts.artifact_dir("train", layout)
    if not folder.is_dir():
        return "unknown"
    h = hashlib.sha256()
    for f in sorted(folder.rglob("*")):
        if f.is_file():
            h.update(f.relative_to(folder).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def warm_up(cfg: StudyConfig) -> None:
    """Compile the engine and features and build every configured agent once, before serving.

    A missing model (say, an agent whose weights were not trained for a layout) fails here, with
    the agent's one-sentence error, rather than in a participant's round. Records each agent's
    artefact hash per layout in :data:`WARM`.
    """
    for layout in cfg.pair_layout_list if cfg.has_pair_rounds else ():
        eng = engine_for(layout, cfg.rules)  # compiled here, not in a pair's first tick
        state = eng.reset(1)
        for a in range(6):
            eng.step(state, np.full((1, 2), a, np.int64), check=False)
    for layout in {*(cfg.layouts if cfg.has_agent_rounds else ()), cfg.tutorial_layout}:
        eng = engine_for(layout, cfg.rules)
        agents = cfg.agents if cfg.has_agent_rounds else ()
        for name in {*agents, cfg.tutorial_agent} if cfg.tutorial or agents else ():
            for ai in ([0, 1] if cfg.counterbalance_agent_index else [cfg.agent_index]):
                agent = make_agent(name, eng.layout, seed=0)
                agent.reset(eng.layout, ai)
                state = eng.reset(1)
                for _ in range(3):
                    a = int(agent.act(state, featurize(eng.layout, state))[0])
                    joint = np.full((1, 2), 4, np.int64)
                    joint[0, ai] = a
                    res = eng.step(state, joint)
                    agent.observe(joint, res)
                    agent.beliefs()
            WARM[f"{name}@{layout}"] = agent_hash(agent, layout)
