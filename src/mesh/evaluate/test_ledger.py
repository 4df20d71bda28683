"""The test-split ledger: one JSON line per evaluation that touched the held-out test split.

The developers' guide says: choose on validation, report on test, touch the test split once per
candidate and list every candidate that reached it. Every command that plays or labels test-split
people, teams or partners (``mesh evaluate`` with a test-split partner, ``mesh strategies assign
--split test``, ``mesh reproduce``, ``mesh run ground-truth-eval``) appends one line here
once its numbers exist: the UTC date, the command line, the git commit (and whether ``src/`` had
uncommitted changes), the candidate agents, the partners and split, the layouts, the seeds and the
result file, if any. Reports built from saved numbers (``mesh run paired``,
``mesh run matching-report``) evaluate nothing and append nothing.

Two ledgers: the project's own experiments (``mesh reproduce``, ``mesh run ground-truth-eval``, ...,
``project=True``) append to the committed ``benchmarks/test_ledger.jsonl`` of the checkout; a user's
own commands (``mesh evaluate``, ``mesh train``, ``mesh strategies assign``) append to
``$MESH_CACHE/test_ledger.jsonl``, so that they never write a tracked file (and say so on screen).
``MESH_TEST_LEDGER`` names one file for both. Lines are only ever appended, never rewritten.
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from mesh.errors import MeshError
from mesh.paths import cache_dir, portable_path, repo_root
from mesh.provenance import git_commit, git_dirty

ENV = "MESH_TEST_LEDGER"
LEDGER = Path("benchmarks") / "test_ledger.jsonl"
TESTBED_PARTNERS = ("signal", "signal-switch", "handover", "handover-switch")  # <tag>:test, <tag>:<class>-test<i>
# Partners (or agents) that are models of test-split people whatever the protocol: the held-out
# proxy, the held-out population and its members, and the paper's human-(ALL) proxy (fitted on every team).
TEST_MODELS = ("h_proxy", "h_population", "h_chef", "h_all")
# Under protocol `all` the library's own human models were fitted on every team, the test split included.
ALL_PROTOCOL_MODELS = ("bc_all", "bc")


def ledger_path(project: bool = False) -> Path:
    """Where lines go: ``$MESH_TEST_LEDGER``; else, for the project's own experiments (``project``) run
    from a checkout, its committed ``benchmarks/test_ledger.jsonl``; else the user's
    ``$MESH_CACHE/test_ledger.jsonl``."""
    if os.environ.get(ENV):
        return Path(os.environ[ENV]).expanduser()
    root = repo_root() if project else None
    return root / LEDGER if root is not None else cache_dir() / LEDGER.name


def test_split_names(names: Iterable[str], protocol: str = "train",
                     gt_test_members: Iterable[str] = ()) -> list[str]:
    """The names among ``names`` (agents or partners) that play as test-split people or partners.

    ``gt_test_members`` are the ground-truth pool's test partners (``gt:<name>`` names one of them).
    """
    members = set(gt_test_members)
    out = []
    for name in names:
        base, _, arg = name.partition(":")
        if (base in TEST_MODELS or (protocol == "all" and base in ALL_PROTOCOL_MODELS)
                or (base == "gt" and (arg == "test" or arg in members))
                or (base in TESTBED_PARTNERS and (arg == "test" or arg.rpartition("-")[2].startswith("test")))):
            out.append(name)
    return out


def entry(command: str, agents: Iterable[str], partners: Iterable[str], layouts: Iterable[str],
          seeds: dict[str, Any], result: str | Path | Iterable[str | Path] | None = None, split: str = "test",
          **extra: Any) -> dict[str, Any]:
    """One ledger line (a dict) for an evaluation that has just run at the current commit."""
    if result is None:
        results = []
    elif isinstance(result, str | Path):
        results = [portable_path(result)]
    else:
        results = [portable_path(r) for r in result]
    return {"date": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"), "command": command,
            "commit": git_commit(), "dirty": git_dirty(), "agents": list(agents), "partners": list(partners),
            "split": split, "layouts": list(layouts), "seeds": seeds, "result": results, **extra}


def append(line: dict[str, Any], path: Path | None = None, project: bool = False) -> Path:
    """Append ``line`` to the ledger as one JSON line; the file is never rewritten.

    The whole line goes out in one ``write`` on a descriptor opened for appending, under an exclusive
    ``flock``, so lines of concurrent evaluations never interleave and a crash leaves whole lines.
    """
    path = ledger_path(project) if path is None else Path(path)
    data = (json.dumps(line, sort_keys=False, default=str) + "\n").encode()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        view = memoryview(data)
        while view:  # a regular file takes the whole line at once; loop only in case it does not
            view = view[os.write(fd, view):]
    finally:
        os.close(fd)  # closing releases the lock
    return path


def record(command: str, agents: Iterable[str], partners: Iterable[str], layouts: Iterable[str],
           seeds: dict[str, Any], result: str | Path | Iterable[str | Path] | None = None, split: str = "test",
           project: bool = False, **extra: Any) -> Path:
    """Append the line of an evaluation that touched ``split`` (see :func:`entry`) to the project's ledger
    (``project``) or the user's (:func:`ledger_path`); the ledger's path."""
    return append(entry(command, agents, partners, layouts, seeds, result, split, **extra), project=project)


def ledgers() -> list[Path]:
    """The ledgers ``mesh ledger`` lists: the project's (in a checkout) and the user's, each once."""
    return list(dict.fromkeys([ledger_path(project=True), ledger_path()]))


def read(path: Path | None = None) -> list[dict[str, Any]]:
    """Every line of the ledger, oldest first ([] if there is none yet)."""
    path = ledger_path() if path is None else Path(path)
    if not path.is_file():
        return []
    rows = []
    for number, text in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not text.strip():
            continue
        try:
            rows.append(json.loads(text))
        except json.JSONDecodeError as exc:
            raise MeshError(f"line {number} of the test ledger {path} is not JSON ({exc.msg}).") from None
    return rows


def summary_line(row: dict[str, Any]) -> str:
    """One line of ``mesh ledger``: date, commit, agents with partners on layouts, the command."""
    commit = (row.get("commit") or "unknown")[:10] + ("+dirty" if row.get("dirty") else "")
    layouts = row.get("layouts") or []
    where = ", ".join(layouts) if len(layouts) <= 2 else f"{len(layouts)} layouts"
    note = f" [{row['recorded']}]" if row.get("recorded") else ""
    return (f"{row.get('date', '?')}  {commit:<16} {', '.join(row.get('agents') or ['-'])} with "
            f"{', '.join(row.get('partners') or ['-'])} ({row.get('split', 'test')}) on {where or '-'}{note}\n"
            f"    $ {row.get('command', '?')}")


__all__ = ["ENV", "LEDGER", "append", "entry", "ledger_path", "read", "record", "summary_line", "test_split_names"]
