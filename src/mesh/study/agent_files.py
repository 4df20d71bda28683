"""Which library files an agent was built from, and their fingerprint: what a study round records as
its agent's hash.

:func:`build_agent` builds an agent by name while :func:`mesh.policies.artifacts.recording_reads`
lists every library file the build resolves: the output library's copy (the cache,
``$MESH_PRETRAINED`` or a ``mesh train --out`` folder) where it has one, else the shipped library's
(``src/mesh/pretrained``). :func:`agent_hash` fingerprints those files; a scripted agent reads none
and is ``builtin``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

from mesh.agents import make_agent
from mesh.env.agent import Agent
from mesh.env.layout import Layout
from mesh.policies import artifacts

BUILTIN = "builtin"  # the hash of a scripted agent: it reads no trained artefact
UNKNOWN = "unknown"  # an agent that is not scripted yet read no library file (never a library agent)
# the modules of scripted agents (their behaviour is code, no trained file): the library's and the
# testbed's partners and cooks of both families
SCRIPTED_MODULES = ("mesh.env.agent", "mesh.agents.scripted", "mesh.experiments.hidden.partners",
                    "mesh.experiments.hidden.cooks", "mesh.experiments.hidden.handover.partners",
                    "mesh.experiments.hidden.handover.cooks")


def library_name(path: Path) -> str:
    """A library file's name inside its library: ``<protocol>/<layout>/<file>`` (the same wherever the library lies)."""
    return "/".join(Path(path).parts[-3:])


_DIGESTS: dict[tuple[str, int, int], bytes] = {}  # (path, size, mtime) -> SHA-256 of the bytes


def _file_digest(path: Path) -> bytes:
    """SHA-256 of a file's bytes, read again only when its size or modification time changed (every
    round start hashes its agent's files)."""
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        _DIGESTS[key] = hashlib.sha256(path.read_bytes()).digest()
    return _DIGESTS[key]


def files_hash(files: Iterable[Path]) -> str:
    """SHA-256 (first 16 hex digits) over the files' library names and the SHA-256 of their bytes, in
    name order."""
    h = hashlib.sha256()
    for name, path in sorted({library_name(f): Path(f) for f in files}.items()):
        h.update(name.encode())
        h.update(b"\0")
        h.update(_file_digest(path))
    return h.hexdigest()[:16]


def build_agent(name: str, layout: Layout, seed: int | None = 0,
                library: artifacts.Library = None) -> tuple[Agent, list[Path]]:
    """``make_agent(name, layout, seed=seed, library=library)`` and the library files it was built from,
    each once in the order resolved (the output library ``library``'s copy where it has one, else the
    shipped one); a model file comes with its manifest (``<name>.json`` beside ``<name>.pt``, which some
    agents read too)."""
    with artifacts.recording_reads() as reads:
        agent = make_agent(name, layout, seed=seed, library=library)
    files: list[Path] = []
    for f in reads:
        manifest = f.with_suffix(".json")
        files += [f, manifest] if f.suffix == ".pt" and manifest.is_file() else [f]
    return agent, list(dict.fromkeys(files))


def agent_hash(agent: Agent, files: list[Path]) -> str:
    """A fingerprint of the artefacts an agent was built from (:func:`build_agent`'s files).

    :func:`files_hash` of those files; ``builtin`` for a scripted agent (``random``, ``stay``,
    ``greedy``, the testbed's ``signal:<split>``, ``signal-cook:<mode>``, ``handover:<split>`` and ``handover-cook:<mode>``), which reads none; ``unknown`` for an agent that read no library file and is not scripted.
    """
    if files:
        return files_hash(files)
    return BUILTIN if type(agent).__module__ in SCRIPTED_MODULES else UNKNOWN
