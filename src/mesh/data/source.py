"""Where the 2019 human trials come from: the pickles shipped in PyPI's ``overcooked-ai==1.1.0``.

Only the data files are read; the package's code is never imported (it breaks on NumPy 2).
Lookup order: ``$MESH_OVERCOOKED_DATA`` (a folder holding the two pickles); an installed
``overcooked_ai_py`` (located without importing it); the cache's extracted copy; else the sdist
is fetched with ``pip download`` and just the two pickles are extracted (atomically).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

from mesh.errors import DataError
from mesh.paths import atomic_write_bytes, cache_dir, portable_path

PACKAGE = "overcooked-ai==1.1.0"
PICKLES = {"train": "clean_train_trials.pickle", "test": "clean_test_trials.pickle"}
_MEMBER_DIR = "overcooked_ai_py/data/human_data/"


def _installed_dir() -> Path | None:
    try:
        spec = importlib.util.find_spec("overcooked_ai_py")  # finds the folder, runs no code of it
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(list(spec.submodule_search_locations)[0]) / "data" / "human_data"


def _complete(folder: Path | None) -> bool:
    return folder is not None and all((folder / name).is_file() for name in PICKLES.values())


def source_dir(download: bool = True) -> Path:
    """The folder holding ``clean_train_trials.pickle`` and ``clean_test_trials.pickle``."""
    env = os.environ.get("MESH_OVERCOOKED_DATA")
    if env:
        folder = Path(env)
        if not _complete(folder):
            raise DataError(f"MESH_OVERCOOKED_DATA='{env}' does not hold both {' and '.join(PICKLES.values())}.")
        return folder
    installed = _installed_dir()
    if _complete(installed):
        return installed  # type: ignore[return-value]
    cached = cache_dir() / "sources" / "overcooked_ai-1.1.0"
    if _complete(cached):
        return cached
    if not download:
        raise DataError(f"the 2019 trials are not available; run `mesh data import` to fetch {PACKAGE}.")
    fetch_sdist(cached)
    return cached


def fetch_sdist(dest: Path) -> None:
    """Download the overcooked-ai 1.1.0 sdist with pip and extract only the two trial pickles."""
    print(f"note: fetching {PACKAGE} from PyPI with pip (its source archive; only the two trial "
          f"pickles are kept, in {portable_path(dest)}; its code is never imported).", file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:", "-q", "-d", tmp, PACKAGE]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        archives = list(Path(tmp).glob("overcooked_ai-1.1.0*.tar.gz"))
        if proc.returncode != 0 or not archives:
            last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            raise DataError(f"could not download {PACKAGE} with pip ({last}); install it with "
                            f"`pip install --no-deps {PACKAGE}` or set MESH_OVERCOOKED_DATA.")
        try:
            with tarfile.open(archives[0]) as tar:
                for member in tar.getmembers():
                    name = member.name.split("/", 1)[-1].removeprefix("src/")
                    if name.startswith(_MEMBER_DIR) and Path(name).name in PICKLES.values() and member.isfile():
                        fh = tar.extractfile(member)
                        assert fh is not None
                        atomic_write_bytes(dest / Path(name).name, fh.read())
        except (tarfile.TarError, OSError) as exc:
            raise DataError(f"the downloaded {PACKAGE} archive is unreadable ({exc}).") from None
    if not _complete(dest):
        raise DataError(f"the {PACKAGE} archive does not contain the trial pickles.")
