"""Committed reports, figures' JSON and benchmark results carry no absolute path (one machine's folders)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from mesh.paths import portable_path, repo_root

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("README.md", "docs", "benchmarks")
REPORTS = (".md", ".json", ".jsonl", ".log", ".csv", ".txt", ".toml")  # reports and results, not scripts
# A path that starts at the file-system root: a '/' at the start of a word (after a space, quote, bracket,
# '=', ':' or ','; not the '/' of a URL's '//' or of a relative path) followed by a folder and another '/';
# and SQLite URLs of an absolute file (sqlite:////...).
ABSOLUTE = re.compile(r"(?:(?<![^\s\"'`(\[=,:])/[A-Za-z][\w.+-]*/[^\s\"'`)\]>,;]*)|sqlite:////[^\s\"'`)]+")
# The documented examples of outputs that cannot be written (docs/cli.md): the same on every Linux machine.
SYSTEM_EXAMPLES = ("/proc/x", "/etc/passwd/x.csv", "/etc/passwd")
# URL paths of the study server (/api/session, /admin/metrics, ...), not files.
SERVER_ROUTES = re.compile(r"/(api|admin|static|ws|healthz)(/|$)")


def _committed_text_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-z", *SCANNED], cwd=ROOT, capture_output=True, check=True).stdout
    return [ROOT / f for f in out.decode().split("\0") if f.endswith(REPORTS)]


def absolute_paths(text: str) -> list[str]:
    """The absolute paths in ``text`` other than the documented system examples."""
    return [m.group(0) for m in ABSOLUTE.finditer(text)
            if m.group(0).rstrip(".") not in SYSTEM_EXAMPLES and not SERVER_ROUTES.match(m.group(0))]


def test_the_scan_finds_absolute_paths():
    assert absolute_paths('"location": "/root/.cache/mesh/trials-v1.npz"') == ["/root/.cache/mesh/trials-v1.npz"]
    assert absolute_paths("see (/work/wt/x/src/mesh) and sqlite:////tmp/a/s.db") == [
        "/work/wt/x/src/mesh", "sqlite:////tmp/a/s.db"]
    assert absolute_paths("`$MESH_CACHE/trials-v1.npz`, src/mesh/x.py, https://a.org/b/c, sqlite:///study.db, "
                          "cache_dir()/sources/x, steps/s, --out /proc/x, POST /api/session") == []


@pytest.mark.skipif(not (ROOT / ".git").exists(), reason="needs the git checkout")
def test_committed_docs_and_results_name_no_absolute_path():
    found = {}
    for path in _committed_text_files():
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        hits = absolute_paths(text)
        if hits:
            found[str(path.relative_to(ROOT))] = hits[:3]
    assert not found, found


def test_portable_path(tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    assert portable_path(tmp_path / "cache" / "trials-v1.npz") == "$MESH_CACHE/trials-v1.npz"
    assert portable_path(tmp_path / "cache") == "$MESH_CACHE"
    assert portable_path(tmp_path / "elsewhere" / "x.json") == str(tmp_path / "elsewhere" / "x.json")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert portable_path(tmp_path / "home" / "mesh-watch" / "belief.png") == "~/mesh-watch/belief.png"
    root = repo_root()
    if root is not None:
        assert portable_path(root / "src" / "mesh" / "pretrained") == "src/mesh/pretrained"
