"""The names of the kitchens: the shipped layouts, the 2019 aliases, the layouts imported with study
data. Read from the files alone (no engine), so that the command line refuses a wrong ``--layout``
before it loads anything heavy; :mod:`mesh.env.layout` parses the layouts themselves."""

from __future__ import annotations

import re
from pathlib import Path

from mesh.paths import datasets_dir

STUDY_LAYOUTS = ("cramped_room", "asymmetric_advantages", "coordination_ring",
                 "forced_coordination", "counter_circuit")

# Names used in the 2019 data and in older overcooked-ai code.
LAYOUT_ALIASES = {
    "simple": "cramped_room",
    "unident_s": "asymmetric_advantages",
    "random1": "coordination_ring",
    "random0": "forced_coordination",
    "random3": "counter_circuit",
    "counter_circuit_o_1order": "counter_circuit",
}

# The testbed's kitchens (mesh.experiments.hidden.family; tests/cli/test_bad_inputs.py compares them): the
# robot plays chef 0 on all of them. On the signal kitchens their hidden orders say so (chef 1 sees them);
# on the handover kitchens nothing in the layout does, so the seat is fixed here, for the study and the CLI.
SIGNAL_KITCHENS = ("signal_split", "signal_corridor", "signal_ring", "signal_room")
HANDOVER_KITCHENS = ("handover_wall", "handover_tall", "handover_wide", "handover_corners")
TESTBED_KITCHENS = SIGNAL_KITCHENS + HANDOVER_KITCHENS
FIXED_AGENT_SEATS = {name: 0 for name in HANDOVER_KITCHENS}  # layout -> the agent's chef, whatever the study says

SHIPPED = Path(__file__).resolve().parent / "env" / "layouts"  # the package's .layout files
_SAFE_NAME = re.compile(r"^[A-Za-z0-9_.\-]{1,80}$")


def layout_names() -> list[str]:
    """Names of the layouts that ship with the package."""
    return sorted(p.name[: -len(".layout")] for p in SHIPPED.iterdir() if p.name.endswith(".layout"))


def imported_layout_path(name: str) -> Path | None:
    """A layout imported with a study's trials by ``mesh data import --study``
    (``$MESH_CACHE/datasets/<dataset>/layouts/<name>.layout``), or None."""
    if not _SAFE_NAME.match(name) or name.startswith("."):
        return None
    hits = sorted(datasets_dir().glob(f"*/layouts/{name}.layout"))
    return hits[0] if hits else None


def imported_layout_names() -> list[str]:
    """Names of the layouts imported with study trials (``mesh data import --study``)."""
    return sorted({p.stem for p in datasets_dir().glob("*/layouts/*.layout")})


def imported_note() -> str:
    names = imported_layout_names()
    return f"; imported with study data: {', '.join(names)}" if names else ""


def unknown_layout_message(name: str) -> str | None:
    """The one-sentence error of :func:`mesh.env.layout.load_layout` for a name it cannot find (None: a
    shipped or imported layout, a 2019 alias, or a ``.layout`` file, whose reading it checks itself)."""
    path = Path(name)
    if path.suffix == ".layout":
        return None if path.is_file() else f"layout file '{name}' does not exist."
    if path.exists():
        return None
    canonical = LAYOUT_ALIASES.get(name, name)
    if (SHIPPED / f"{canonical}.layout").is_file() or imported_layout_path(canonical) is not None:
        return None
    return f"unknown layout '{name}'; known layouts: {', '.join(layout_names())}{imported_note()}."
