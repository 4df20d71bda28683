"""Print the paired population table of two saved ``mesh evaluate --partner h_population --json`` outputs.

Per (layout, position): both agents' mean soups over the population members, the mean per-member
difference A − B with its 95% t interval, the paired t-test p, the verdict, Holm over the file's
cells and the difference per training seed (:func:`mesh.evaluate.paired.paired_rows`). Both files
must come from the same games. Built from saved numbers: it records nothing in the test ledger.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from mesh.errors import MeshError
from mesh.evaluate.paired import markdown, paired_rows
from mesh.paths import atomic_write_text


@dataclass
class Config:
    """The two evaluations and where the rows go."""

    a: Path = field(metadata={"help": "Agent A's `mesh evaluate --partner h_population --json` output."})
    b: Path = field(metadata={"help": "Agent B's, from the same games."})
    json: Path | None = field(default=None, metadata={"help": "Also write the rows here."})


def _read(path: Path) -> list[dict]:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        raise MeshError(f"'{path}' is not the JSON output of `mesh evaluate --json`.") from None


def main(config: Config) -> int:
    """Print the table (and write the rows)."""
    rows = paired_rows(_read(config.a), _read(config.b))
    print(markdown(rows))
    if config.json:
        atomic_write_text(config.json, json.dumps(rows, indent=1) + "\n")
    return 0


__all__ = ["Config", "main"]
