"""Bad inputs: how long twelve wrong names and values take to be refused, an old commit and this checkout side by side.

Each case is one ``mesh`` command line with a bad name or value (an unknown agent, a strategy index
past the layout's strategies, a layout, layout file or trial that does not exist, a training seed never trained, a choice outside its values, an
agent that the study does not have); ``mesh --help`` is timed too, as the floor every command pays.
Each run is its own process (``python -m mesh ...``, ``PYTHONPATH`` at its arm's ``src`` and a metadata folder with
that arm's own ``pyproject.toml`` entry points, so the old arm does not meet the installed plugins), the old
commit's source extracted with ``git archive`` into the cache (``$MESH_CACHE/bench/src-<commit>/``,
never tracked); old and new alternate within every round. Prints, per case, the median wall seconds
of each arm, its exit status and how many lines it wrote on stderr, and the new arm's line.

Run: ``mesh bench bad_inputs [--rounds 3] [--out FILE]``.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import typer

from benchmarks.train import old_source

_META: dict[Path, Path] = {}  # an arm's source -> its metadata folder (arm_metadata)
# (what is wrong, the words after `mesh`); {tmp} is a fresh folder of the run
CASES = [
    ("the CLI's own start (no error)", ["--help"]),
    ("unknown agent", ["evaluate", "--agent", "nosuch", "--partner", "h_proxy", "--layout", "cramped_room"]),
    ("strategy index past K", ["evaluate", "--agent", "strategy:5", "--partner", "h_proxy", "--layout", "cramped_room"]),
    ("unknown held-out chef", ["evaluate", "--agent", "baseline", "--partner", "h_chef:nosuch:0", "--layout",
                               "cramped_room"]),
    ("unknown ground-truth partner", ["evaluate", "--agent", "baseline", "--partner", "gt:nosuch", "--layout",
                                      "cramped_room"]),
    ("unknown layout (show)", ["strategies", "show", "kitchen"]),
    ("unknown layout (assign)", ["strategies", "assign", "--layout", "kitchen"]),
    ("unknown trial id", ["data", "show", "kitchen-train-1"]),
    ("unknown training stage", ["train", "--layout", "cramped_room", "--stage", "foo"]),
    ("unknown --gg choice", ["study", "analyze", "--gg", "foo", "--out", "{tmp}/analysis"]),
    ("favoured agent not in the study", ["study", "simulate", "--participants", "1", "--favoured", "nosuch",
                                         "--db", "sqlite:///{tmp}/sim.db"]),
    ("training seed never trained", ["evaluate", "--agent", "baseline", "--partner", "h_proxy", "--layout",
                                     "cramped_room", "--train-seed", "9"]),
    ("layout file that is not there", ["evaluate", "--agent", "baseline", "--partner", "h_proxy", "--layout",
                                       "{tmp}/nowhere.layout"]),
]


def _pyproject(commit: str | None) -> str:
    """The text of ``pyproject.toml`` at ``commit`` (None: this checkout's)."""
    repo = Path(__file__).resolve().parents[1]
    if commit is None:
        return (repo / "pyproject.toml").read_text(encoding="utf-8")
    return subprocess.run(["git", "-C", str(repo), "show", f"{commit}:pyproject.toml"], capture_output=True,
                          text=True, check=True).stdout


def arm_metadata(label: str, pyproject: str) -> Path:
    """A folder holding a ``mesh`` distribution's metadata with the entry points of ``pyproject`` alone
    (``$MESH_CACHE/bench/meta-<label>/``), put first on the arm's path: each arm's agent plugins are its
    own, not those of the installed checkout (an entry point to a module the old commit lacks would
    fail every agent lookup there)."""
    import tomllib  # noqa: PLC0415  only the bench reads TOML here

    groups = tomllib.loads(pyproject).get("project", {}).get("entry-points", {})
    base = Path(os.environ.get("MESH_CACHE", Path.home() / ".cache" / "mesh")) / "bench" / f"meta-{label}"
    info = base / "mesh-0.1.0.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mesh\nVersion: 0.1.0\n", encoding="utf-8")
    (info / "entry_points.txt").write_text(
        "".join(f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in eps.items()) + "\n" for group, eps in groups.items()),
        encoding="utf-8")
    return base


def _once(src: Path, words: list[str], timeout_s: float) -> dict:
    """One run of ``mesh WORDS`` with the source at ``src`` (and the metadata folder beside it in
    ``_META``): wall seconds, status, stderr lines."""
    with tempfile.TemporaryDirectory() as tmp:
        args = [w.replace("{tmp}", tmp) for w in words]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(map(str, (_META.get(src, src), src)))}
        t0 = time.perf_counter()
        try:
            done = subprocess.run([sys.executable, "-m", "mesh", *args], env=env, cwd=tmp, capture_output=True,
                                  text=True, timeout=timeout_s)
            code, err = done.returncode, done.stderr
        except subprocess.TimeoutExpired as exc:
            code, err = "timeout", (exc.stderr or b"").decode() if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        wall = time.perf_counter() - t0
    lines = [line.replace(tmp, "{tmp}") for line in err.splitlines() if line.strip()]  # no one run's folder
    return {"wall_s": round(wall, 2), "status": code, "stderr_lines": len(lines),
            "line": lines[-1][:200] if lines else ""}


def main(rounds: int = typer.Option(3, min=1, help="rounds; each runs every case once per arm, old and new alternating"),
         old_commit: str = typer.Option("6e3295f", help="the commit whose code is the old arm"),
         timeout_s: float = typer.Option(180.0, help="a run taking longer is stopped (its status: timeout)"),
         out: Path | None = typer.Option(None, help="also write the table to this file"),
         as_json: bool = typer.Option(False, "--json", help="print the JSON report")) -> None:
    """Seconds to refuse twelve bad inputs (and `mesh --help`): the old commit and this checkout side by side."""
    sources = {"old": old_source(old_commit), "new": Path(__file__).resolve().parents[1] / "src"}
    _META[sources["old"]] = arm_metadata("old", _pyproject(old_commit))
    _META[sources["new"]] = arm_metadata("new", _pyproject(None))
    load_before = list(os.getloadavg())
    runs: dict[str, dict[str, list[dict]]] = {label: {"old": [], "new": []} for label, _ in CASES}
    for r in range(rounds):
        for label, words in CASES:
            for side in (("old", "new") if r % 2 == 0 else ("new", "old")):
                runs[label][side].append(_once(sources[side], words, timeout_s))
    report = {"old_commit": old_commit, "rounds": rounds, "python": sys.version.split()[0],
              "loadavg_before": load_before, "loadavg_after": list(os.getloadavg()), "cases": []}
    for label, words in CASES:
        row = {"case": label, "command": "mesh " + " ".join(words)}
        for side in ("old", "new"):
            got = runs[label][side]
            row[side] = {"median_s": statistics.median(g["wall_s"] for g in got), "runs_s": [g["wall_s"] for g in got],
                         "status": got[-1]["status"], "stderr_lines": got[-1]["stderr_lines"], "line": got[-1]["line"]}
        report["cases"].append(row)
    if as_json:
        print(json.dumps(report, indent=2))
    text = _table(report)
    if not as_json:
        print(text)
    if out is not None:
        out.write_text(text + "\n", encoding="utf-8")


def _table(report: dict) -> str:
    lines = [f"mesh bench bad_inputs --rounds {report['rounds']}: wall seconds (median of {report['rounds']}), exit "
             f"status, stderr lines; old = {report['old_commit']}, new = this checkout (Python {report['python']})",
             f"{'case':<34} {'old s':>7} {'st':>7} {'ln':>3}   {'new s':>6} {'st':>3} {'ln':>3}   command"]
    for row in report["cases"]:
        old, new = row["old"], row["new"]
        lines.append(f"{row['case']:<34} {old['median_s']:>7.2f} {old['status']!s:>7} {old['stderr_lines']:>3}   "
                     f"{new['median_s']:>6.2f} {new['status']!s:>3} {new['stderr_lines']:>3}   {row['command']}")
    lines.append("")
    lines.append("the new arm's lines:")
    lines += [f"  {row['case']}: {row['new']['line']}" for row in report["cases"] if row["new"]["line"]]
    lines.append(f"load average before {report['loadavg_before']}, after {report['loadavg_after']}")
    return "\n".join(lines)
