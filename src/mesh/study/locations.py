"""Where study databases live unless a command is told: in the cache, never the current folder.

``mesh study serve``, ``export`` and ``analyze`` default to one study database in the cache
(``$MESH_CACHE/study/study.db``); ``mesh study simulate`` defaults to a new database of its own
each run (``$MESH_CACHE/study/simulated/seed<S>-<UTC time>.db``), so bots never share a study's
database or its slots.
"""

from __future__ import annotations

import time
from pathlib import Path

from mesh.paths import cache_dir


def study_folder() -> Path:
    folder = cache_dir() / "study"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def default_study_db() -> str:
    """The database URL of ``mesh study serve`` (and ``export``/``analyze``) when neither ``--db``
    nor the config names one."""
    return f"sqlite:///{study_folder() / 'study.db'}"


def new_simulation_db(seed: int) -> str:
    """A database URL for one ``mesh study simulate`` run that no earlier run wrote."""
    folder = study_folder() / "simulated"
    folder.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    path = folder / f"seed{seed}-{stamp}.db"
    n = 1
    while path.exists():
        n += 1
        path = folder / f"seed{seed}-{stamp}-{n}.db"
    return f"sqlite:///{path}"
