"""Write the people section of the results from saved numbers: identification with κ, the per-layout verdict.

Reads a reproduce summary (``docs/figures/results/summary_train.json``), the paired rows of the
adaptive agent against the equal-compute control (``mesh run paired --a A.json --b CONTROL.json --json C``)
and, optionally, a ground-truth evaluation's JSON; evaluates nothing, so it records nothing in the
test ledger.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from mesh.experiments.reproduce.matching import kappa_lines, people_verdicts
from mesh.paths import write_or_print


@dataclass
class Config:
    """The saved numbers the section is written from, and where it goes."""

    summary: Path = field(metadata={"help": "A reproduce summary JSON (docs/figures/results/summary_train.json)."})
    control: Path = field(metadata={"help": "The paired rows of mesh-adapt against the control (mesh run paired "
                                            "... --json)."})
    truth: Path | None = field(default=None, metadata={"help": "A ground-truth evaluation's JSON."})
    rule: str = field(default="sample", metadata={"help": "The action rule the rows were played under."})
    md: Path | None = field(default=None, metadata={"help": "Write the Markdown here (default: print it)."})


def main(config: Config) -> int:
    """Print (or write) the section."""
    unseen = json.loads(config.summary.read_text())["identification"]["unseen"]
    rows = json.loads(config.control.read_text())
    truth = json.loads(config.truth.read_text()) if config.truth else {}
    lines = ["### Identification of unseen people, with Cohen's κ", "", *kappa_lines(unseen), "",
             *people_verdicts(list(unseen), {"control": {f"{config.rule}/mesh-adapt": rows}}, unseen, config.rule,
                              truth)]
    write_or_print("\n".join(lines) + "\n", config.md)
    return 0


__all__ = ["Config", "main"]
