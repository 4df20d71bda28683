"""docs/tutorial.md runs as written: its ``bash`` blocks, in order, in a temporary folder with a
temporary cache (the 2019 sources linked from the user's cache where it has them), with ``mesh``
this checkout's command; then the artefacts each step promises exist and the checkout is as it was."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "tutorial.md"


def tutorial_script(text: str) -> str:
    """The tutorial's ``bash`` blocks, in order, as one script."""
    return "\n".join(re.findall(r"^```bash\n(.*?)^```", text, re.S | re.M))


def _git_status() -> str | None:
    if not (ROOT / ".git").exists():
        return None
    return subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout


def test_the_script_is_every_bash_block():
    script = tutorial_script("x\n```bash\necho a\n```\n```toml\nno = 1\n```\n```bash\necho b\necho c\n```\n")
    assert script == "echo a\n\necho b\necho c\n"
    assert "mesh study analyze" in tutorial_script(DOC.read_text(encoding="utf-8"))


def test_the_tutorial_runs_as_written_and_leaves_the_checkout_clean(tmp_path):
    before = _git_status()
    cache = tmp_path / "cache"
    cache.mkdir()
    own = Path(os.environ.get("MESH_CACHE") or Path.home() / ".cache" / "mesh")
    if (own / "sources").is_dir():  # the 2019 sources, so that no run downloads them again
        (cache / "sources").symlink_to(own / "sources")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "mesh").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m mesh "$@"\n')
    (bin_dir / "mesh").chmod(0o755)
    src = str(ROOT / "src")
    env = {**os.environ, "MESH_CACHE": str(cache), "TMPDIR": str(tmp_path),
           "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
           "PYTHONPATH": os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p)}
    env.pop("MESH_STRATEGY_RESULTS", None)
    script = "set -eu\n" + tutorial_script(DOC.read_text(encoding="utf-8")) + "\necho WORKDIR=$PWD\n"
    proc = subprocess.run(["bash", "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    work = Path(proc.stdout.strip().splitlines()[-1].removeprefix("WORKDIR="))
    assert work.parent == tmp_path  # `cd "$(mktemp -d)"` went to a folder of its own
    assert "12/12 simulated participants completed" in proc.stdout
    assert "6 trials" in proc.stdout and "serve count matches score in 6 of 6 trials" in proc.stdout
    assert (cache / "strategies" / "train" / "lab_kitchen.json").exists()
    library = cache / "library" / "train" / "lab_kitchen"
    assert any(library.glob("baseline*")) and any(library.glob("strategy_0*"))
    assert proc.stdout.count("agent=mesh (chef") == 2 and proc.stdout.count("agent=baseline (chef") == 2
    assert "8/8 simulated participants completed" in proc.stdout
    assert (work / "analysis" / "report.md").exists() and (work / "analysis" / "anova.csv").exists()
    if before is not None:
        assert _git_status() == before
