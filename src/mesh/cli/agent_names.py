"""Agent and partner names of ``mesh watch``, ``mesh demo`` and ``mesh play``, checked from the names and
the library's small JSON manifests alone (no torch, no engine), so that a bad one is refused in one
sentence (status 2) before anything heavy loads. What only loading can tell (a library file not
trained yet) is left to the loaders.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import typer

import mesh

# The library's names (mesh.agents.*, the ground-truth experiment's entry point), with what may follow
# the colon: None nothing, "<k>" an index, "<name>" a word, "[<epsilon>]" an optional share.
LIBRARY_FORMS: dict[str, str | None] = {
    "baseline": None, "baseline+1M": None, "bc": "<k>", "bc_all": None, "greedy": "[<epsilon>]", "gt": "<name>",
    "gt-adapt": None, "gt-mesh": None, "gt-mesh-bayes": None, "gt_br": "<k>", "gt_generalist": None,
    "h_all": None, "h_chef": "<trial_id>:<player>", "h_population": None, "h_proxy": None, "mesh": None,
    "mesh-adapt": None, "mesh-bayes": None, "mesh-bc": None, "mesh-complement": None, "popgen": None,
    "random": None, "stay": None, "strategy": "<k>",
}
# The hidden-order testbed's names (mesh.experiments.hidden.agents), which play only on its kitchens.
HIDDEN_FORMS: dict[str, str | None] = {
    "signal": "<split or style>", "signal-switch": "<split or style>", "signal-cook": "<mode>",
    "hidden_br": "<k>", "hidden_generalist": None, "hidden_history": None, "hidden-adapt": None,
    "hidden-permuted": None, "hidden-mesh": None, "hidden-mesh-permuted": None,
}
HIDDEN_LAYOUTS = ("signal_split", "signal_corridor", "signal_ring", "signal_room")  # .kitchens.LAYOUTS
COOK_MODES = ("matched:0", "matched:1", "onion", "tomato", "coin", "adaptive", "permuted", "oracle:<t>")
SIGNAL_SPLITS = ("train", "validation", "test")
_STYLE = re.compile(r"^left-(onion|tomato)-(train|validation|test)\d+$")  # .partners.draw_styles' names
GT_SPLITS = ("train", "validation", "test", "irl")
ANY_LAYOUT = ("greedy", "random", "stay")  # scripted: they play on every kitchen


def spelled(forms: dict[str, str | None] | None = None) -> str:
    """Every name (of ``forms``, default all) as a user types it: ``baseline, bc:<k>, greedy[:<epsilon>], ...``."""
    def one(name: str, form: str | None) -> str:
        return name if form is None else f"{name}[:{form[1:-1]}]" if form.startswith("[") else f"{name}:{form}"

    return ", ".join(one(n, f) for n, f in (forms or {**LIBRARY_FORMS, **HIDDEN_FORMS}).items())


def _ground_truth_partners(layout: str) -> list[str] | None:
    """The partner names of ``layout``'s ground-truth pool (its manifest, where one is shipped), else None."""
    env = os.environ.get("MESH_PRETRAINED")
    root = Path(env) if env else Path(mesh.__file__).resolve().parent / "pretrained"
    path = root / "train" / layout / "ground_truth.json"
    try:
        return [str(p["name"]) for p in json.loads(path.read_text(encoding="utf-8"))["partners"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def problem(name: str, layout: str) -> str | None:
    """Why ``name`` cannot play on ``layout`` (one sentence), or None."""
    base, colon, arg = name.partition(":")
    hidden = layout in HIDDEN_LAYOUTS
    forms = {**LIBRARY_FORMS, **HIDDEN_FORMS}
    if base not in forms:
        return f"unknown agent '{name}'; the agents are {spelled()}."
    if base in HIDDEN_FORMS and not hidden:
        return f"'{name}' plays only on the hidden-order kitchens ({', '.join(HIDDEN_LAYOUTS)}), not on {layout}."
    if hidden and base not in HIDDEN_FORMS and base not in ANY_LAYOUT:
        return (f"'{name}' does not play on the hidden-order kitchen {layout}; there the agents are "
                f"{spelled(HIDDEN_FORMS)} (and greedy, random, stay).")
    form = forms[base]
    if form is None:
        return f"'{base}' takes nothing after a colon (got '{name}')." if colon else None
    if form.startswith("["):
        try:
            return None if not arg or 0.0 <= float(arg) <= 1.0 else f"'{name}': after the colon, a share from 0 to 1."
        except ValueError:
            return f"'{name}': after the colon, a share from 0 to 1."
    if not arg:
        return f"'{base}' needs {base}:{form}."
    if form == "<k>" and not arg.isdigit():
        return f"'{name}': after the colon, an index ({base}:0, {base}:1, ...)."
    if base == "signal-cook":
        kind, _, t = arg.partition(":")
        ok = arg in COOK_MODES or (kind == "oracle" and t.isdigit())
        return None if ok else f"unknown cook mode '{arg}'; the modes are {', '.join(COOK_MODES)}."
    if base in ("signal", "signal-switch") and arg not in SIGNAL_SPLITS and not _STYLE.match(arg):
        return (f"unknown signalling partner '{arg}'; name a split ({', '.join(SIGNAL_SPLITS)}) or a style "
                f"(left-onion-test0, left-tomato-train2, ...).")
    if base == "gt" and arg not in GT_SPLITS:
        partners = _ground_truth_partners(layout)
        if partners is not None and arg not in partners:
            return (f"no ground-truth partner '{arg}' on {layout}; use gt:<split> ({', '.join(GT_SPLITS)}) or "
                    f"gt:<partner> ({', '.join(partners)}).")
    return None


def check(name: str | None, option: str, layout: str) -> None:
    """A usage error (one line, status 2) for a name :func:`problem` refuses."""
    if name is None:
        return
    why = problem(name, layout)
    if why:
        raise typer.BadParameter(why, param_hint=f"'{option}'")


def keeps_belief(name: str) -> bool:
    """Whether the agent's belief is worth showing: the adaptive agents' (a scripted cook of the testbed
    that never reads it, e.g. ``signal-cook:coin``, keeps one it does not act on)."""
    base, _, arg = name.partition(":")
    if base == "signal-cook":
        return arg.partition(":")[0] in ("adaptive", "permuted", "oracle")
    return True


__all__ = ["problem", "check", "spelled", "keeps_belief", "HIDDEN_LAYOUTS"]
