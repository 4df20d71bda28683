"""The README's main job (the one-line demo between its ``main job`` markers) runs as written, with
``mesh`` this checkout's command and a temporary home and cache, prints what the README promises and
what benchmarks/results/demo_output.txt shows, and leaves the checkout as it was (the train/evaluate/watch
example: tests/test_readme_example.py)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
needs_checkout = pytest.mark.skipif(not (ROOT / ".git").exists(), reason="needs the git checkout")


def main_job(text: str) -> str:
    """The command between the README's ``main job`` markers (one line)."""
    block = re.search(r"<!-- main job:.*?-->\n```bash\n(.*?)```\n<!-- main job: end -->", text, re.S)
    assert block is not None, "the README lost its main-job markers"
    lines = block.group(1).strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def _git_status() -> str:
    return subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT, capture_output=True,
                          text=True, check=True).stdout


def _run(script: str, tmp_path: Path) -> subprocess.CompletedProcess:
    """``script`` in bash from the checkout, ``mesh`` this checkout's, home and cache under ``tmp_path``."""
    bin_dir, home, cache = tmp_path / "bin", tmp_path / "home", tmp_path / "cache"
    for d in (bin_dir, home, cache):
        d.mkdir(exist_ok=True)
    (bin_dir / "mesh").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m mesh "$@"\n')
    (bin_dir / "mesh").chmod(0o755)
    src = str(ROOT / "src")
    env = {**os.environ, "HOME": str(home), "MESH_CACHE": str(cache), "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
           "PYTHONPATH": os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p)}
    for name in ("MESH_TEST_LEDGER", "MESH_PRETRAINED", "MESH_STRATEGY_RESULTS"):
        env.pop(name, None)
    return subprocess.run(["bash", "-c", "set -eu\n" + script], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=1800)


def test_the_main_job_is_found():
    text = "a\n<!-- main job: x -->\n```bash\nmesh demo\n```\n<!-- main job: end -->\n```bash\npip install -e .\n```\n"
    assert main_job(text) == "mesh demo"
    assert main_job(README.read_text(encoding="utf-8")).startswith("mesh demo")


@needs_checkout
def test_the_main_job_runs_as_written_and_leaves_the_checkout_clean(tmp_path):
    before = _git_status()
    done = _run(main_job(README.read_text(encoding="utf-8")), tmp_path)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    # what the README promises: a line per game, a summary table, a GIF, the belief over time
    assert "MESH               with gt:cook4 (cook)" in done.stdout and "belief cook " in done.stdout
    assert "soups per game" in done.stdout and "both active (s)" in done.stdout and "In short:" in done.stdout
    demo = tmp_path / "cache" / "demo"
    assert any(demo.glob("mesh-with-*.gif")) and (demo / "belief-asymmetric_advantages.png").is_file()
    assert _git_status() == before
    # nothing in the home folder but other programs' own caches (matplotlib's font list)
    assert not [p.name for p in (tmp_path / "home").iterdir() if not p.name.startswith(".")]
    committed = (ROOT / "benchmarks" / "results" / "demo_output.txt").read_text(encoding="utf-8")
    assert done.stdout == committed.split("\n", 1)[1], "rerun `mesh demo` and commit benchmarks/results/demo_output.txt"
