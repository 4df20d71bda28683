"""Output paths of the commands, checked before any work starts.

A command that writes a file or folder the user named calls :func:`check_output` first, so that
``--out /proc/x`` fails at once, in one sentence, instead of after minutes of fitting.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import typer

from mesh.errors import MeshError

_click = typer.core._click  # the click that typer >= 0.29 ships


def _nearest_existing(path: Path) -> Path:
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe


def check_output(path: Path | str | None, option: str, kind: str = "file") -> Path | None:
    """Raise :class:`MeshError` now if the file (``kind="file"``) or folder (``"dir"``) ``path``,
    given as ``option``, cannot be written; ``None`` passes. Creates nothing."""
    if path is None:
        return None
    path = Path(path).expanduser()
    if kind == "file" and path.is_dir():
        raise MeshError(f"{option} {path} is a folder; give a file name.")
    if kind == "dir" and path.exists() and not path.is_dir():
        raise MeshError(f"{option} {path} is a file, not a folder.")
    if kind == "file" and path.exists() and not os.access(path, os.W_OK):
        raise MeshError(f"{option} {path} cannot be written (permission denied).")
    # The folder that would receive the new entries: the path itself (an existing folder), else the
    # nearest existing parent. Creating (and at once deleting) a temporary file there is the one test
    # that also catches read-only mounts and pseudo file systems such as /proc.
    start = path if kind == "dir" and path.is_dir() else path.parent
    folder = _nearest_existing(start)
    if not folder.is_dir():
        raise MeshError(f"{option} {path} cannot be written: {folder} is a file, not a folder.")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        reason = (exc.strerror or str(exc)).lower()
        raise MeshError(f"{option} {path} cannot be written: {folder} does not accept new files ({reason}).") from None
    return path


def check_existing_database(url: str, given: bool, option: str = "--db") -> None:
    """For the commands that read a study's data: when the SQLite database ``url`` names a file that is not
    there, a usage error if the user ``given`` it, else an error naming the default; other databases are
    checked on connecting."""
    if not url.startswith("sqlite:///"):
        return
    database = url.removeprefix("sqlite:///").partition("?")[0]
    if not database or database == ":memory:" or database.startswith("file:") or Path(database).is_file():
        return
    if given:
        raise _click.exceptions.BadParameter(f"the study database '{database}' does not exist.",
                                             param_hint=f"'{option}'")
    raise MeshError(f"no study database at {database} (where `mesh study serve` stores); give {option} URL.")


def check_database(url: str, option: str = "--db") -> None:
    """For a SQLite database URL, :func:`check_output` on its file; other databases are checked on connecting."""
    if not url.startswith("sqlite"):
        return
    from sqlalchemy.engine import make_url  # noqa: PLC0415  heavy: SQLAlchemy, only for a database URL
    from sqlalchemy.exc import ArgumentError  # noqa: PLC0415  heavy: as above

    try:
        database = make_url(url).database
    except ArgumentError:
        return  # the engine's own check names the bad URL
    if database and database != ":memory:" and not database.startswith("file:"):
        check_output(Path(database), option)
