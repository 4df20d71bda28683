"""Provenance blocks for reports: where the data came from, how much, when, with which mesh.

:func:`build_provenance` returns a JSON-able dict (``result.json``'s ``provenance``) and
:func:`provenance_markdown` its Markdown block, which reports put first. A report on data that
contains any simulated participant says so in bold.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.exc import ArgumentError

import mesh
from mesh.paths import portable_path

# Query parameters of a database URL that can carry a secret (dropped from reports).
_SECRET_PARAMS = ("pass", "pwd", "secret", "token", "key", "auth", "cred")


def redact_url(url: str) -> str:
    """``url`` with user name, password and secret-looking query parameters removed.

    ``postgresql://ann:pw@db.lab/study?sslmode=require&password=x`` becomes
    ``postgresql://db.lab/study?sslmode=require``. A string SQLAlchemy cannot parse is returned
    with everything before an ``@`` cut off.
    """
    try:
        u = sa.engine.make_url(url)
    except (ArgumentError, ValueError):
        return url.rsplit("@", 1)[-1] if "@" in url else url
    keep = {k: v for k, v in u.query.items() if not any(s in k.lower() for s in _SECRET_PARAMS)}
    # URL.set() treats None as "unchanged"; the URL is a named tuple, so replace the fields directly.
    return u._replace(username=None, password=None).set(query=keep).render_as_string(hide_password=False)


def database_source(url: str) -> dict[str, str]:
    """The ``source`` of :func:`build_provenance` for a study database (credentials stripped)."""
    return {"kind": "database", "location": redact_url(url)}


def trial_store_source(path: str | Path) -> dict[str, str]:
    """The ``source`` of :func:`build_provenance` for a trial store file or folder."""
    return {"kind": "trial store", "location": portable_path(path)}


def digest(value: Any) -> str:
    """``sha256:`` and 16 hex digits of the canonical JSON of ``value`` (sorted keys)."""
    blob = json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)
    return "sha256:" + hashlib.sha256(blob.encode()).hexdigest()[:16]


def file_digest(path: str | Path) -> str:
    """``sha256:`` and 16 hex digits of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return "sha256:" + h.hexdigest()[:16]


def _read_git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def _read_git_dirty() -> bool | None:
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
                             cwd=Path(__file__).resolve().parent, capture_output=True, text=True, timeout=10,
                             check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return bool(out.stdout.strip())


# The source tree's state when this process loaded mesh: a long run (a training pipeline, the study
# server) records the code it runs, even if the checkout moves on while it works.
_LOADED_COMMIT = _read_git_commit()
_LOADED_DIRTY = _read_git_dirty()


def git_commit() -> str | None:
    """The repository's HEAD commit when this process loaded mesh (None outside a git checkout)."""
    return _LOADED_COMMIT


def git_dirty() -> bool | None:
    """Whether tracked files under ``src/`` differed from HEAD when this process loaded mesh (None
    outside a git checkout)."""
    return _LOADED_DIRTY


def mesh_build() -> dict[str, Any]:
    """mesh's version, the git commit of its source tree (None outside a checkout) and whether
    tracked files under ``src/`` differ from that commit."""
    return {"mesh_version": mesh.__version__, "git_commit": git_commit(), "git_dirty": git_dirty()}


def build_provenance(
    source: dict[str, str],
    counts: dict[str, int],
    *,
    digests: dict[str, str] | None = None,
    n_simulated: int = 0,
    simulated: bool | None = None,
    created: datetime | None = None,
) -> dict[str, Any]:
    """The provenance of one report.

    ``source``: :func:`database_source` or :func:`trial_store_source` (or any ``{"kind", "location"}``);
    ``counts``: what the report rests on (e.g. participants, rounds; or trials); ``digests``: name ->
    digest of each configuration or input (see :func:`digest`, :func:`file_digest`); ``n_simulated``:
    simulated participants among them; ``simulated`` (default ``n_simulated > 0``): whether the
    report rests on simulated data. ``created`` defaults to now (UTC).
    """
    when = (created or datetime.now(UTC)).astimezone(UTC).replace(microsecond=0)
    return {
        "source": dict(source),
        "counts": {k: int(v) for k, v in counts.items()},
        "created_utc": when.isoformat().replace("+00:00", "Z"),
        **mesh_build(),
        "digests": dict(digests or {}),
        "simulated": bool(n_simulated > 0 if simulated is None else simulated),
        "n_simulated": int(n_simulated),
    }


def provenance_markdown(prov: dict[str, Any]) -> str:
    """The Markdown provenance block of :func:`build_provenance`'s dict (a bold line first when
    the data are simulated), ending with a blank line."""
    lines = ["## Provenance", ""]
    if prov["simulated"]:
        n_total = prov["counts"].get("participants")
        who = (
            f"{prov['n_simulated']} of {n_total} participants are simulated"
            if prov["n_simulated"] and n_total is not None
            else "the data are simulated"
        )
        lines += [f"**Simulated data: {who}; nothing here is a result about people.**", ""]
    src = prov["source"]
    commit = prov.get("git_commit")
    build = f"mesh {prov['mesh_version']}, " + (
        f"commit {commit[:12]}" + (" with uncommitted changes" if prov.get("git_dirty") else "")
        if commit
        else "commit unknown (not a git checkout)"
    )
    rows = [
        ("Data source", f"{src['kind']} `{src['location']}`"),
        ("Counts", ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in prov["counts"].items()) or "-"),
        ("Created (UTC)", prov["created_utc"]),
        ("Software", build),
        ("Digests", ", ".join(f"{k.replace('_', ' ')} `{v}`" for k, v in prov["digests"].items()) or "-"),
    ]
    lines += ["| | |", "|---|---|", *[f"| {k} | {v} |" for k, v in rows], ""]
    return "\n".join(lines) + "\n"
