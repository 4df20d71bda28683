"""Where MESH keeps its cache, and atomic file writes."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path


def cache_dir() -> Path:
    """The cache folder: ``$MESH_CACHE`` if set, else ``~/.cache/mesh``; created on demand."""
    root = Path(os.environ.get("MESH_CACHE") or Path.home() / ".cache" / "mesh")
    root.mkdir(parents=True, exist_ok=True)
    return root


def datasets_dir() -> Path:
    """Where imported datasets live (``<cache>/datasets/<name>/``; written by ``mesh data import --study``)."""
    return cache_dir() / "datasets"


def repo_root() -> Path | None:
    """The checkout this package runs from (the folder holding ``pyproject.toml`` and ``src/mesh``), if any."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / "pyproject.toml").is_file() and (root / "src" / "mesh").is_dir() else None


def portable_path(path: str | Path) -> str:
    """``path`` as a report or JSON file written for others should show it: ``$MESH_CACHE/...`` inside
    the cache, relative to the checkout inside it, ``~/...`` inside the home folder, else as given.

    Committed reports must not carry one machine's folders (a home, a worktree), so every generator
    that records where its inputs came from passes them through here.
    """
    resolved = Path(path).expanduser().resolve()
    cache = Path(os.environ.get("MESH_CACHE") or Path.home() / ".cache" / "mesh").expanduser().resolve()
    if resolved == cache or cache in resolved.parents:
        rel = resolved.relative_to(cache).as_posix()
        return "$MESH_CACHE" if rel == "." else f"$MESH_CACHE/{rel}"
    root = repo_root()
    if root is not None and (resolved == root or root in resolved.parents):
        return resolved.relative_to(root).as_posix()
    home = Path.home().resolve()
    if home != Path("/") and home in resolved.parents:
        return f"~/{resolved.relative_to(home).as_posix()}"
    return str(path)


class FolderOverride:
    """A folder that a ``with`` block sets for the code it calls (the innermost block wins): how a
    command hands a destination down without an environment variable."""

    def __init__(self) -> None:
        self._stack: list[Path] = []

    @contextmanager
    def use(self, root: Path | str | None) -> Iterator[None]:
        """Inside the block, :meth:`get` is ``root`` (None: leave it as it is)."""
        if root is not None:
            self._stack.append(Path(root))
        try:
            yield
        finally:
            if root is not None:
                self._stack.pop()

    def get(self) -> Path | None:
        """The folder of the innermost enclosing block, or None."""
        return self._stack[-1] if self._stack else None


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Write ``path`` through ``write(tmp_path)`` into a temporary file, then rename it into place.

    A crash midway never leaves a half-written ``path``: the rename is atomic on POSIX.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp creates 0600; give the file ordinary permissions
    try:
        write(tmp_path)
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Atomically write ``data`` to ``path``."""
    return atomic_write(path, lambda p: p.write_bytes(data))


def atomic_write_text(path: Path, text: str) -> Path:
    """Atomically write ``text`` (UTF-8) to ``path``."""
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))



def write_or_print(text: str, path: Path | None) -> None:
    """Atomically write ``text`` to ``path``, or print it to stdout when ``path`` is None (a report's
    ``--md`` option)."""
    if path is None:
        print(text)
    else:
        atomic_write_text(path, text)
