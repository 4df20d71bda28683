"""The README's "Train one agent, evaluate it, watch it" block runs as written: with ``HOME`` and the
cache in a temporary folder (the 2019 sources linked from the user's cache where it has them) and
``mesh`` this checkout's command; then what each line promises exists and the checkout is as it was."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SECTION = "## Train one agent, evaluate it, watch it"


def example_script(text: str) -> str:
    """The first ``bash`` block after the section heading."""
    block = re.search(r"^```bash\n(.*?)^```", text.split(SECTION, 1)[1], re.S | re.M)
    assert block is not None, "the README's example section has no bash block"
    return block.group(1)


def _git_status() -> str | None:
    if not (ROOT / ".git").exists():
        return None
    return subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout


def test_the_example_is_five_commands_of_the_mesh_command_line():
    lines = example_script(README.read_text(encoding="utf-8")).strip().splitlines()
    assert len(lines) == 5 and all(x.startswith("mesh ") for x in lines)
    assert [x.split()[1] for x in lines] == ["train", "evaluate", "evaluate", "evaluate", "watch"]


def test_the_readme_example_runs_as_written_and_leaves_the_checkout_clean(tmp_path):
    before = _git_status()
    home, cache, bin_dir = tmp_path / "home", tmp_path / "cache", tmp_path / "bin"
    for d in (home, cache, bin_dir):
        d.mkdir()
    own = Path(os.environ.get("MESH_CACHE") or Path.home() / ".cache" / "mesh")
    if (own / "sources").is_dir():  # the 2019 sources, so that no run downloads them again
        (cache / "sources").symlink_to(own / "sources")
    (bin_dir / "mesh").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m mesh "$@"\n')
    (bin_dir / "mesh").chmod(0o755)
    src = str(ROOT / "src")
    env = {**os.environ, "HOME": str(home), "MESH_CACHE": str(cache), "TMPDIR": str(tmp_path),
           "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
           "PYTHONPATH": os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p)}
    env.pop("MESH_STRATEGY_RESULTS", None)
    env.pop("MESH_PRETRAINED", None)
    env.pop("MESH_TEST_LEDGER", None)  # the user's own ledger, in the cache, as a user's run writes it
    script = "set -eu\n" + example_script(README.read_text(encoding="utf-8"))
    proc = subprocess.run(["bash", "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    library = home / "mesh-library" / "train" / "cramped_room"
    assert (library / "baseline.pt").exists() and (library / "baseline.json").exists()
    assert proc.stdout.count("agent=baseline (chef") == 4 and proc.stdout.count("agent=mesh (chef") == 2
    assert (home / "mesh-watch" / "frame.png").exists() and (home / "mesh-watch" / "summary.json").exists()
    ledger = (cache / "test_ledger.jsonl").read_text(encoding="utf-8")  # the user's, not the checkout's
    assert "~/mesh-library" in ledger and "~/mesh-watch" in ledger and str(home) not in ledger  # named by symbol
    if before is not None:
        assert _git_status() == before
