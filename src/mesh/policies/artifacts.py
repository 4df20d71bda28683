"""The pretrained policy library on disk: paths, model files, manifests, missing-artefact errors.

Layout: ``src/mesh/pretrained/<protocol>/<layout>/<name>.pt`` plus ``<name>.json`` (the manifest:
command, seed, git commit, metrics, config, created time). Names: ``bc_all``, ``h_proxy``,
``bc_<k>``, ``baseline``, ``strategy_<k>`` (PPO training seed s > 0: ``baseline-s<s>``,
``strategy_<k>-s<s>``), and ``irl_theta.json`` (a manifest-style JSON only).
``$MESH_PRETRAINED`` points the library at another folder (tests use a temporary one).

Reading looks in two places, first the output library, then the shipped one; training writes only
to the output library (:func:`output_root`): the folder passed as ``library`` (``mesh train --out
DIR`` as ``PipelineConfig.out`` and ``Job.out``, ``mesh evaluate --library DIR``), else
``$MESH_PRETRAINED`` when set, else the cache (``$MESH_CACHE/library``). The installed package's
files are written only when asked (``mesh train --into-package``).

:func:`recording_reads` lists the library files resolved inside a block (a study server hashes the
artefacts each agent was really built from).
"""

from __future__ import annotations

import io
import json
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Any

import torch

from mesh.errors import ArtifactError, MeshError
from mesh.paths import atomic_write_bytes, atomic_write_text, cache_dir
from mesh.provenance import git_commit, git_dirty

PROTOCOLS = ("train", "all")


def pretrained_root() -> Path:
    """The library folder: ``$MESH_PRETRAINED`` if set, else the package's ``pretrained/``."""
    env = os.environ.get("MESH_PRETRAINED")
    return Path(env) if env else Path(__file__).resolve().parents[1] / "pretrained"


Library = Path | str | None  # an output library folder; None: the default one (output_root)


def output_root(library: Library = None) -> Path:
    """Where new artefacts go: ``library`` when given, else ``$MESH_PRETRAINED``, else ``$MESH_CACHE/library``."""
    if library is not None:
        return Path(library)
    env = os.environ.get("MESH_PRETRAINED")
    return Path(env) if env else cache_dir() / "library"


def library_roots(library: Library = None) -> list[Path]:
    """The folders an artefact is looked up in, in order: the output library, then the shipped one."""
    roots: list[Path] = []
    for root in (output_root(library), pretrained_root()):
        if root.resolve() not in [r.resolve() for r in roots]:
            roots.append(root)
    return roots


_READS: ContextVar[list[Path] | None] = ContextVar("mesh_artifact_reads", default=None)


@contextmanager
def recording_reads() -> Iterator[list[Path]]:
    """Inside the block, every existing library file :func:`artifact_path` resolves is appended to the
    list it yields (in the order resolved, repeats included)."""
    token = _READS.set([])
    try:
        yield _READS.get()
    finally:
        _READS.reset(token)


def check_protocol(protocol: str) -> str:
    if protocol not in PROTOCOLS:
        raise MeshError(f"unknown protocol '{protocol}'; use train or all.")
    return protocol


def artifact_dir(protocol: str, layout: str, library: Library = None) -> Path:
    """The folder new artefacts of a layout are written to: ``<output root>/<protocol>/<layout>`` (not created)."""
    return output_root(library) / check_protocol(protocol) / layout


def artifact_path(protocol: str, layout: str, name: str, suffix: str = ".pt", library: Library = None) -> Path:
    """The artefact file to read: the output library's (``library``) if it has one, else the shipped library's path."""
    check_protocol(protocol)
    for root in library_roots(library):
        path = root / protocol / layout / f"{name}{suffix}"
        if path.is_file():
            if (reads := _READS.get()) is not None:
                reads.append(path)
            return path
    return pretrained_root() / protocol / layout / f"{name}{suffix}"


def seeded_name(name: str, train_seed: int = 0) -> str:
    """A PPO policy's library name for a training seed: ``baseline`` (seed 0), ``baseline-s1``, ..."""
    seed = int(train_seed)
    if seed < 0:
        raise MeshError(f"a training seed must be at least 0, got {seed}.")
    return name if seed == 0 else f"{name}-s{seed}"


def train_command(layout: str, protocol: str) -> str:
    """The command that makes a layout's library artefacts."""
    return f"mesh train --layout {layout} --protocol {protocol}"


def missing_error(name: str, layout: str, protocol: str, command: str | None = None) -> ArtifactError:
    """The one-sentence error for a missing artefact, naming the command that makes it."""
    cmd = command or train_command(layout, protocol)
    return ArtifactError(f"no pretrained '{name}' for layout {layout} (protocol {protocol}); run `{cmd}`.")


def require(path: Path, name: str, layout: str, protocol: str, command: str | None = None) -> Path:
    """``path`` if it exists, else raise :func:`missing_error`."""
    if not Path(path).is_file():
        raise missing_error(name, layout, protocol, command)
    return Path(path)


def save_model(path: Path, payload: dict[str, Any]) -> Path:
    """Atomically ``torch.save`` a dict (state dicts, tensors, plain values) to ``path``."""
    buf = io.BytesIO()
    torch.save(payload, buf)
    return atomic_write_bytes(Path(path), buf.getvalue())


def load_model(path: Path) -> dict[str, Any]:
    """Read a file written by :func:`save_model` (tensors and plain values only)."""
    try:
        return torch.load(Path(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure means a bad file
        raise ArtifactError(f"the model file '{path}' is corrupted ({exc.__class__.__name__}).") from None


def write_manifest(path: Path, command: str, seed: int | None, metrics: dict, config: dict,
                   **extra: Any) -> Path:
    """Write the JSON manifest beside an artefact (``path`` is the .json file)."""
    doc = {"command": command, "seed": seed, "git_commit": git_commit(), "git_dirty": git_dirty(), "metrics": metrics,
           "config": config, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **extra}
    return atomic_write_text(Path(path), json.dumps(doc, indent=2, sort_keys=False) + "\n")


def read_manifest(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ArtifactError(f"the manifest '{path}' is missing or unreadable ({exc.__class__.__name__}).") from None


def fingerprint(layout: str, protocol: str, name: str, library: Library = None) -> str | None:
    """An id of a library artefact's current version (its manifest's created time and seed)."""
    path = artifact_path(protocol, layout, name, ".json", library)
    if not path.is_file():
        return None
    doc = read_manifest(path)
    return f"{doc.get('created')}:{doc.get('seed')}"
