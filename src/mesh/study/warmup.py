"""Before a study server serves: every configured agent built and stepped once, and hashed by the
library files it was really built from (:func:`mesh.policies.artifacts.recording_reads`: the output
library's copy, the cache's or ``$MESH_PRETRAINED``'s, where it has one, else the shipped library's)."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from mesh.agents import make_agent
from mesh.env.agent import Agent
from mesh.env.features import featurize
from mesh.env.layout import Layout, layout_source
from mesh.policies import artifacts
from mesh.study.config import StudyConfig
from mesh.study.game import engine_for

# "agent@layout" -> artefact hash, filled by warm_up (once per process: the server and its tests)
WARM: dict[str, str] = {}
BUILTIN = "builtin"  # the hash of a scripted agent: it reads no trained artefact
UNKNOWN = "unknown"  # an agent that is not scripted yet read no library file (never a library agent)
SCRIPTED_MODULES = ("mesh.env.agent", "mesh.agents.scripted")


def layout_texts(cfg: StudyConfig) -> dict[str, str]:
    """The text of every layout the config names (shipped names and .layout paths)."""
    return {name: layout_source(name) for name in {*cfg.layouts, *cfg.pair_layout_list, cfg.tutorial_layout}}


def library_name(path: Path) -> str:
    """A library file's name inside its library: ``<protocol>/<layout>/<file>`` (the same wherever the library lies)."""
    return "/".join(Path(path).parts[-3:])


def files_hash(files: Iterable[Path]) -> str:
    """SHA-256 (first 16 hex digits) over the files' library names and bytes, in name order."""
    h = hashlib.sha256()
    for name, path in sorted({library_name(f): Path(f) for f in files}.items()):
        h.update(name.encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def build_agent(name: str, layout: Layout, seed: int | None = 0) -> tuple[Agent, list[Path]]:
    """``make_agent(name, layout, seed=seed)`` and the library files it was built from, each once in the
    order resolved (the output library's copy where it has one, else the shipped one); a model file
    comes with its manifest (``<name>.json`` beside ``<name>.pt``, which some agents read too)."""
    with artifacts.recording_reads() as reads:
        agent = make_agent(name, layout, seed=seed)
    files: list[Path] = []
    for f in reads:
        manifest = f.with_suffix(".json")
        files += [f, manifest] if f.suffix == ".pt" and manifest.is_file() else [f]
    return agent, list(dict.fromkeys(files))


def agent_hash(agent: Agent, files: list[Path]) -> str:
    """A fingerprint of the artefacts an agent was built from (:func:`build_agent`'s files).

    :func:`files_hash` of those files; ``builtin`` for a scripted agent (``random``, ``stay``,
    ``greedy``), which reads none; ``unknown`` for an agent that read no library file and is not scripted.
    """
    if files:
        return files_hash(files)
    return BUILTIN if type(agent).__module__ in SCRIPTED_MODULES else UNKNOWN


def warm_up_jobs(cfg: StudyConfig) -> list[tuple[str, str]]:
    """The (agent, layout) pairs a server builds before it serves (pair layouts as ``("", layout)``)."""
    jobs = [("", layout) for layout in (cfg.pair_layout_list if cfg.has_pair_rounds else ())]
    agents = cfg.agents if cfg.has_agent_rounds else ()
    names = sorted({*agents, cfg.tutorial_agent}) if cfg.tutorial or agents else []
    for layout in sorted({*(cfg.layouts if cfg.has_agent_rounds else ()), cfg.tutorial_layout}):
        jobs += [(name, layout) for name in names]
    return jobs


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
        for ai in ([0, 1] if cfg.counterbalance_agent_index else [cfg.agent_index]):
            agent, files = build_agent(name, eng.layout, seed=0)
            hashes.add(agent_hash(agent, files))
            agent.reset(eng.layout, ai)
            state = eng.reset(1)
            for _ in range(3):
                a = int(agent.act(state, featurize(eng.layout, state))[0])
                joint = np.full((1, 2), 4, np.int64)
                joint[0, ai] = a
                res = eng.step(state, joint)
                agent.observe(joint, res)
                agent.beliefs()
        (h,) = hashes  # both positions load the same files
        WARM[f"{name}@{layout}"] = h
        if step is not None:
            where = sorted({str(f.parent.parent.parent) for f in files})
            step(f"built {name} for {layout} (artefacts {h}" + (f" from {', '.join(where)})" if where else ")"))
