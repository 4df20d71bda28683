"""Saved strategy results: ``<root>/<protocol>/<layout>.json`` and reading them back.

The package ships the 2019-trial results under ``src/mesh/pretrained/strategies/<protocol>/`` so later
stages (policy training) read team → strategy maps without refitting; ``mesh strategies fit --all
--protocol P --out src/mesh/pretrained/strategies`` remakes them.
"""

from __future__ import annotations

import json
import os
from contextlib import AbstractContextManager
from pathlib import Path

from mesh.errors import ArtifactError
from mesh.paths import FolderOverride, atomic_write_text, cache_dir
from mesh.strategy.errors import StrategyError

PROTOCOLS = ("all", "train")
STUDY_LAYOUTS = ("cramped_room", "asymmetric_advantages", "coordination_ring", "forced_coordination", "counter_circuit")
RESULTS_ENV = "MESH_STRATEGY_RESULTS"


_RESULTS = FolderOverride()


def results_from(root: Path | str) -> AbstractContextManager[None]:
    """Inside the block, strategy results (and so population labels and job keys) come from ``root``."""
    return _RESULTS.use(root)


def committed_results_dir() -> Path:
    """The package's ``pretrained/strategies``; a :func:`results_from` folder, or
    ``$MESH_STRATEGY_RESULTS`` when set, instead."""
    if (root := _RESULTS.get()) is not None:
        return root
    env = os.environ.get(RESULTS_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1] / "pretrained" / "strategies"


def result_path(root: Path, layout: str, protocol: str) -> Path:
    """Where the result of ``layout`` under ``protocol`` lives below ``root``."""
    check_protocol(protocol)
    return Path(root) / protocol / f"{layout}.json"


def check_protocol(protocol: str) -> str:
    """``protocol`` if known, else :class:`StrategyError`."""
    if protocol not in PROTOCOLS:
        raise StrategyError(f"Unknown data protocol {protocol!r}: use 'all' (every team) or 'train' (train split).")
    return protocol


def write_result(root: Path, result: dict) -> Path:
    """Atomically write ``result`` as JSON; returns its path."""
    path = result_path(root, result["layout"], result["protocol"])
    return atomic_write_text(path, json.dumps(result, indent=1, ensure_ascii=False) + "\n")


def load_result(layout: str, protocol: str = "all", root: Path | None = None) -> dict:
    """A saved result; :class:`ArtifactError` naming the command that makes it when missing.

    Without ``root``: the committed results, else what ``mesh strategies fit`` saved by default
    (``$MESH_CACHE/strategies``), which is where the strategies of a layout imported from a study
    (``mesh data import --study``) are.
    """
    path = result_path(root or committed_results_dir(), layout, protocol)
    if root is None and not path.is_file() and layout not in STUDY_LAYOUTS:
        cached = result_path(cache_dir() / "strategies", layout, protocol)
        path = cached if cached.is_file() else path
    if not path.is_file():
        raise ArtifactError(
            f"No strategy result at {path}; make it with "
            f"`mesh strategies fit --layout {layout} --protocol {protocol} --out {path.parent.parent}`."
        )
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"The strategy result {path} is not valid JSON ({exc.msg}); refit it.") from None


def load_assignments(
    layout: str, protocol: str = "all", root: Path | None = None, include_holdout: bool = False
) -> dict[str, int]:
    """Team → strategy index of ``layout`` from the committed (or ``root``'s) result.

    ``include_holdout`` adds the held-out teams (the test split under protocol ``train``) placed by
    the fitted recogniser without refitting.
    """
    result = load_result(layout, protocol, root)
    out = {str(t): int(s) for t, s in result["assignments"].items()}
    if include_holdout:
        out.update({str(t): int(s) for t, s in (result.get("holdout_assignments") or {}).items()})
    return out
