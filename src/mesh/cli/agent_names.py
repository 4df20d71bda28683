"""Agent and partner names of ``mesh watch``, ``mesh demo`` and ``mesh play``, checked from the names and
the library's small JSON manifests alone (no torch, no engine), so that a bad one is refused in one
sentence (status 2) before anything heavy loads. What only loading can tell (a library file not
trained yet) is left to the loaders.
"""

from __future__ import annotations

import typer

from mesh.cli.options import (
    AGENT_FORMS,
    AGENT_LAYOUTS,
    ANY_LAYOUT,
    COOK_MODES,
    GT_SPLITS,
    HANDOVER_COOK_MODES,
    HANDOVER_KITCHENS,
    HIDDEN_KITCHENS,
    SIGNAL_KITCHENS,
    SIGNAL_SPLITS,
    agent_list,
    agent_problem,
)

# One table of names for every command (mesh.cli.options.AGENT_FORMS, which tests/cli/test_bad_inputs.py
# compares with the registry): the library's, and the testbed's, which play only on its kitchens (each
# family's partners and scripted cooks on that family's, the trained cooks on all of them).
HIDDEN_FORMS: dict[str, str | None] = {n: f for n, f in AGENT_FORMS.items() if n in AGENT_LAYOUTS}
LIBRARY_FORMS: dict[str, str | None] = {n: f for n, f in AGENT_FORMS.items() if n not in AGENT_LAYOUTS}
HIDDEN_LAYOUTS = HIDDEN_KITCHENS  # .family.LAYOUTS: the signal kitchens, then the handover ones


def spelled(forms: dict[str, str | None] | None = None) -> str:
    """Every name (of ``forms``, default all) as a user types it: ``baseline, bc:<k>, greedy[:<epsilon>], ...``."""
    if forms is None:
        return agent_list()
    return ", ".join(n if f is None else f"{n}[:{f[1:-1]}]" if f.startswith("[") else f"{n}:{f}"
                     for n, f in forms.items())


def problem(name: str, layout: str) -> str | None:
    """Why ``name`` cannot play on ``layout`` (one sentence), or None: the checks of ``mesh evaluate``
    (:func:`mesh.cli.options.agent_problem`), a testbed agent off its kitchens said in these commands' words."""
    base = name.partition(":")[0]
    own = AGENT_LAYOUTS.get(base, ())
    if base in HIDDEN_FORMS and layout not in own:
        what = ("hidden-order kitchens" if own == SIGNAL_KITCHENS else "handover kitchens" if own == HANDOVER_KITCHENS
                else "testbed's kitchens")
        return f"'{name}' plays only on the {what} ({', '.join(own)}), not on {layout}."
    return agent_problem(name, [layout])


def check(name: str | None, option: str, layout: str) -> None:
    """A usage error (one line, status 2) for a name :func:`problem` refuses."""
    if name is None:
        return
    why = problem(name, layout)
    if why:
        raise typer.BadParameter(why, param_hint=f"'{option}'")


def keeps_belief(name: str) -> bool:
    """Whether the agent's belief is worth showing: the adaptive agents' (a scripted cook of the testbed
    that never reads it, e.g. ``signal-cook:coin`` or ``handover-cook:top``, keeps one it does not act on)."""
    base, _, arg = name.partition(":")
    if base in ("signal-cook", "handover-cook"):
        return arg.partition(":")[0] in ("adaptive", "permuted", "oracle")
    return True


__all__ = ["problem", "check", "spelled", "keeps_belief", "HIDDEN_LAYOUTS", "ANY_LAYOUT", "COOK_MODES",
           "HANDOVER_COOK_MODES", "GT_SPLITS", "SIGNAL_SPLITS"]
