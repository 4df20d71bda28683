"""Option checks shared by the commands: a value outside its choices, a layout or an agent that does not
exist, is a usage error (exit 2), found before the command loads anything heavy (from names and the
library's small JSON manifests alone)."""

from __future__ import annotations

import json
import os
import re
import tomllib
from collections.abc import Callable
from pathlib import Path

import typer

import mesh
from mesh.layout_names import (
    HANDOVER_KITCHENS,
    LAYOUT_ALIASES,
    SIGNAL_KITCHENS,
    STUDY_LAYOUTS,
    TESTBED_KITCHENS,
    imported_layout_names,
    layout_names,
    unknown_layout_message,
)
from mesh.paths import cache_dir


def choice(*allowed: str) -> Callable:
    """A typer option callback that accepts only ``allowed`` (each value of a repeatable option).

    Raising :class:`typer.BadParameter` makes a bad value a usage error: one line, status 2, with the
    option's name, before the command starts.
    """

    def check(value):
        values = value if isinstance(value, list | tuple) else [value]
        bad = [v for v in values if v is not None and v not in allowed]
        if bad:
            raise typer.BadParameter(f"'{bad[0]}' is not one of {', '.join(allowed)}.")
        return value

    return check


def layout(trainable: bool = False) -> Callable:
    """A typer option callback that refuses a layout the command cannot find (each value of a repeatable
    option), from the layout files alone: any name :func:`mesh.env.layout.load_layout` takes, or with
    ``trainable`` only the shipped and imported layouts, as ``mesh train`` plans them."""

    def check(value):
        values = value if isinstance(value, list | tuple) else [value]
        for name in (v for v in values if v is not None):
            if trainable:
                known = set(layout_names()) | set(imported_layout_names())
                message = None if name in known else f"unknown layout '{name}'; known layouts: {', '.join(sorted(known))}."
            else:
                message = unknown_layout_message(name)
            if message:
                raise typer.BadParameter(message)
        return value

    return check


def study_layout(note: str = "") -> Callable:
    """A typer option callback that accepts only the five layouts of the 2019 trials (each value of a
    repeatable option), as the strategy commands fit them; ``note`` follows the list in the message."""

    def check(value):
        values = value if isinstance(value, list | tuple) else [value]
        bad = [v for v in values if v is not None and v not in STUDY_LAYOUTS]
        if bad:
            raise typer.BadParameter(f"unknown layout '{bad[0]}'; the layouts of the 2019 trials are "
                                     f"{', '.join(STUDY_LAYOUTS)}{note}.", param_hint="'--layout'")
        return value

    return check


def trial_layout() -> Callable:
    """A typer option callback that accepts only layouts with trials (each value of a repeatable option):
    the five of the 2019 trials (or their 2019 aliases) and those imported with study data."""

    def check(value):
        values = value if isinstance(value, list | tuple) else [value]
        imported = imported_layout_names()
        for name in (v for v in values if v is not None):
            if name not in STUDY_LAYOUTS and name not in LAYOUT_ALIASES and name not in imported:
                more = f" and the imported layouts {', '.join(imported)}" if imported else ""
                raise typer.BadParameter(f"unknown layout '{name}'; the trials cover {', '.join(STUDY_LAYOUTS)}"
                                         f"{more} (see `mesh data list`).", param_hint="'--layout'")
        return value

    return check


def committed_strategies_dir() -> Path:
    """The committed strategy results (``$MESH_STRATEGY_RESULTS`` when set), as
    :func:`mesh.strategy.artefacts.committed_results_dir` finds them."""
    env = os.environ.get("MESH_STRATEGY_RESULTS")
    return Path(env) if env else Path(mesh.__file__).resolve().parent / "pretrained" / "strategies"


# ---- agent names, checked from the library's manifests alone (no torch, no engine) ----

# Every agent name the library and the ground-truth experiment (its `mesh.agents` entry point) register,
# with what follows the colon of those that take one (None: nothing may follow; [...]: something may). The
# registry says the
# same (`mesh.agents.registry.agent_forms`; tests/cli/test_bad_inputs.py compares the two).
AGENT_FORMS: dict[str, str | None] = {
    "baseline": None, "baseline+1M": None, "bc": "<k>", "bc_all": None, "greedy": "[<epsilon>]", "gt": "<name>",
    "gt-adapt": None, "gt-mesh": None, "gt-mesh-bayes": None, "gt_br": "<k>", "gt_generalist": None,
    "h_all": None, "h_chef": "<trial_id>:<player>", "h_population": None, "h_proxy": None, "mesh": None,
    "mesh-adapt": None, "mesh-bayes": None, "mesh-bc": None, "mesh-complement": None, "popgen": None,
    "random": None, "stay": None, "strategy": "<k>",
    # the testbed (mesh.experiments.hidden.agents), both families; the registry holds no form for these
    "handover": "<split|style>", "handover-cook": "<mode>", "handover-switch": "<split|style>",
    "hidden-adapt": None, "hidden-mesh": None, "hidden-mesh-permuted": None, "hidden-permuted": None,
    "hidden_br": "<c>", "hidden_generalist": None, "hidden_history": None, "signal": "<split|style>",
    "signal-cook": "<mode>", "signal-switch": "<split|style>",
}
AGENT_FORMS = dict(sorted(AGENT_FORMS.items()))
# the testbed's kitchens (mesh.experiments.hidden.family.LAYOUTS): the only layouts of its agents; the
# signal family's have hidden orders, the handover family's a convention the state erases
HIDDEN_KITCHENS = TESTBED_KITCHENS
# the names that play only on some layouts (the registry's `layouts=`; `mesh evaluate --all` plays those):
# the trained cooks on every testbed kitchen, each family's partners and scripted cooks on its own
AGENT_LAYOUTS: dict[str, tuple[str, ...]] = {
    **{name: TESTBED_KITCHENS for name in ("hidden-adapt", "hidden-mesh", "hidden-mesh-permuted", "hidden-permuted",
                                           "hidden_br", "hidden_generalist", "hidden_history")},
    **{name: SIGNAL_KITCHENS for name in ("signal", "signal-cook", "signal-switch")},
    **{name: HANDOVER_KITCHENS for name in ("handover", "handover-cook", "handover-switch")}}
AGENT_LAYOUTS = dict(sorted(AGENT_LAYOUTS.items()))
ANY_LAYOUT = ("greedy", "random", "stay")  # scripted: they play on every kitchen, the testbed's too
# <family>-cook:<mode> (mesh.experiments.hidden.cooks.MODES and .handover.cooks.MODES, <c> spelled out)
COOK_MODES = ("matched:0", "matched:1", "onion", "tomato", "coin", "adaptive", "permuted", "oracle:<t>")
HANDOVER_COOK_MODES = ("matched:0", "matched:1", "top", "bottom", "coin", "adaptive", "permuted", "oracle:<t>")
# <family>:<split|style>: a split, or one style of .partners.draw_styles (.handover.partners.draw_styles)
SIGNAL_SPLITS = ("train", "validation", "test")
SIGNAL_STYLE = re.compile(r"^left-(onion|tomato)-(train|validation|test)\d+$")
HANDOVER_STYLE = re.compile(r"^(top|bottom)-taker-(train|validation|test)\d+$")
# each family's partner and cook names: (cook modes, partner style, the partners' word, two styles for example)
FAMILY_NAMES = {"signal": (COOK_MODES, SIGNAL_STYLE, "signalling", "left-onion-test0, left-tomato-train2"),
                "handover": (HANDOVER_COOK_MODES, HANDOVER_STYLE, "handover", "top-taker-test0, bottom-taker-train3")}
# the entry points whose names AGENT_FORMS holds; a plugin beyond them may register any name
KNOWN_PLUGINS = ("mesh.experiments.ground_truth.agents", "mesh.experiments.hidden.agents")
GT_SPLITS = ("train", "validation", "test", "irl")  # gt:<split> (mesh.experiments.ground_truth.agents)


def agent_list() -> str:
    """The agent names as a user types them: ``baseline, bc:<k>, ..., strategy:<k>``."""
    return ", ".join(_spelled(name, form) for name, form in AGENT_FORMS.items())


def _spelled(name: str, form: str | None) -> str:
    """``strategy:<k>``, ``greedy[:<epsilon>]`` or the plain name."""
    if form is None:
        return name
    return f"{name}[:{form[1:-1]}]" if form.startswith("[") else f"{name}:{form}"


def _other_plugins() -> bool:
    """Whether an installed ``mesh.agents`` entry point beyond :data:`KNOWN_PLUGINS` may add names."""
    from importlib.metadata import entry_points  # noqa: PLC0415  read only when an unknown name is met

    return any(ep.module not in KNOWN_PLUGINS for ep in entry_points(group="mesh.agents"))


def _library_roots(library: Path | None) -> list[Path]:
    """The folders a library file is read from, in :func:`mesh.policies.artifacts.library_roots`' order."""
    env = os.environ.get("MESH_PRETRAINED")
    first = Path(library) if library is not None else Path(env) if env else cache_dir() / "library"
    shipped = Path(env) if env else Path(mesh.__file__).resolve().parent / "pretrained"
    return [first] if first.resolve() == shipped.resolve() else [first, shipped]


def _manifest(protocol: str, layout: str, name: str, library: Path | None) -> dict | None:
    """The JSON manifest of library file ``name`` (first found, as the loaders read it), or None."""
    for root in _library_roots(library):
        path = root / protocol / layout / f"{name}.json"
        if path.is_file():
            try:
                return json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                return None
    return None


def _strategy_count(layout: str, protocol: str) -> int | None:
    """K of a study layout's committed strategies (the ``k`` that ``mesh train`` trains), else None."""
    path = committed_strategies_dir() / protocol / f"{layout}.json"
    if layout not in STUDY_LAYOUTS or not path.is_file():
        return None
    try:
        return int(json.loads(path.read_text(encoding="utf-8"))["k"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _indices(base: str, n: int) -> str:
    """``strategy:0 alone``, ``strategy:0 and strategy:1``, ``strategy:0 to strategy:3``."""
    return f"{base}:0 alone" if n == 1 else f"{base}:0 and {base}:1" if n == 2 else f"{base}:0 to {base}:{n - 1}"


def agent_problem(name: str, layouts: list[str], protocol: str = "train", library: Path | None = None) -> str | None:
    """Why ``name`` cannot be an agent on ``layouts`` (one sentence), or None, from the names and the
    library's small JSON files alone: an unknown name, a missing or surplus ``:<arg>``, an index past
    the layout's strategies (``strategy:<k>``, ``bc:<k>``) or classes (``gt_br:<k>``), a ``gt:<name>``
    or ``h_chef:<trial_id>:<player>`` that the layout's manifest does not list. What only loading
    can tell (a missing file that ``mesh train`` makes) is left to the loaders."""
    base, colon, arg = name.partition(":")
    if base not in AGENT_FORMS:
        if _other_plugins():
            return None  # a plugin's name: the registry knows
        return f"unknown agent '{name}'; the agents are {agent_list()}."
    own = AGENT_LAYOUTS.get(base)
    elsewhere = [lay for lay in layouts if own is not None and lay not in own]
    if elsewhere:
        return (f"agent '{base}' plays only on {', '.join(own)} (not {elsewhere[0]}); give one of them with "
                f"--layout, or --all for all of them.")
    on_hidden = [lay for lay in layouts if lay in HIDDEN_KITCHENS]
    if on_hidden and own is None and base not in ANY_LAYOUT:
        there = on_hidden[0]
        hidden = ", ".join(_spelled(n, AGENT_FORMS[n]) for n, lays in AGENT_LAYOUTS.items() if there in lays)
        what = "hidden-order kitchen" if there in SIGNAL_KITCHENS else "handover kitchen"
        return (f"agent '{name}' does not play on the {what} {there}; there the agents are "
                f"{hidden} (and {', '.join(ANY_LAYOUT)}).")
    form = AGENT_FORMS[base]
    if form is None:
        return f"agent '{base}' takes nothing after a colon (got '{name}'); the agents are {agent_list()}." if colon else None
    if form.startswith("["):  # greedy[:<epsilon>]: a share of random moves
        try:
            ok = not arg or 0.0 <= float(arg) <= 1.0
        except ValueError:
            ok = False
        return None if ok else f"agent '{name}': the part after the colon is a share of random moves from 0 to 1."
    if not arg:
        example = {"<k>": "0", "<c>": "0", "<split|style>": "test", "<split>": "test", "<mode>": "adaptive"}.get(form)
        return f"agent '{base}' needs {base}:{form}" + (f", e.g. {base}:{example}." if example else ".")
    if form == "<c>" and not (arg.isdigit() and int(arg) < 2):
        return f"agent '{name}': the part after the colon is a convention class, {base}:0 or {base}:1."
    family = base.partition("-")[0]
    if base.endswith("-cook") and family in FAMILY_NAMES:
        modes = FAMILY_NAMES[family][0]
        kind, _, t = arg.partition(":")
        ok = arg in modes or (kind == "oracle" and t.isdigit())
        return None if ok else f"unknown cook mode '{arg}'; the modes are {', '.join(modes)}."
    if form == "<split|style>" and arg not in SIGNAL_SPLITS and not FAMILY_NAMES[family][1].match(arg):
        _, _, word, examples = FAMILY_NAMES[family]
        return (f"unknown {word} partner '{arg}'; name a split ({', '.join(SIGNAL_SPLITS)}) or a style "
                f"({examples}, ...).")
    for lay in layouts:
        if form == "<k>":
            if not arg.isdigit():
                return f"agent '{name}': the part after the colon is an index ({base}:0, {base}:1, ...)."
            if base == "gt_br":
                manifest = _manifest("train", lay, "ground_truth", library)
                count = len(manifest.get("classes", [])) if manifest else None
                what = "style classes of the ground-truth pool"
            else:
                count, what = _strategy_count(lay, protocol), f"{protocol} strategies"
            if count is not None and int(arg) >= count:
                return f"agent '{name}' does not exist on {lay}: it has {count} {what}, so {_indices(base, count)}."
        elif base == "h_chef":
            manifest = _manifest("train", lay, "population", library)
            members = manifest.get("members") if manifest else None
            if isinstance(members, list) and arg not in members:
                trials = ", ".join(dict.fromkeys(m.rpartition(":")[0] for m in members))
                return (f"no held-out chef '{arg}' on {lay}: members are h_chef:<trial_id>:<player> with player 0 "
                        f"or 1 and trial_id one of {trials}.")
        elif base == "gt" and arg not in GT_SPLITS:
            manifest = _manifest("train", lay, "ground_truth", library)
            partners = [p.get("name") for p in manifest.get("partners", [])] if manifest else None
            if partners is not None and arg not in partners:
                return (f"no ground-truth partner '{arg}' on {lay}; use gt:<split> ({', '.join(GT_SPLITS)}) "
                        f"or gt:<partner> ({', '.join(map(str, partners))}).")
    return None


# the names whose agents are no PPO policy of the library: a training seed does not choose them
SEEDLESS = ("bc", "bc_all", "greedy", "gt", "h_all", "h_chef", "h_population", "h_proxy", "handover", "handover-cook",
            "handover-switch", "random", "signal", "signal-cook", "signal-switch", "stay")


def train_seed_problem(names: list[str], layouts: list[str], seeds: tuple[int, ...], protocol: str = "train",
                       library: Path | None = None) -> str | None:
    """Why ``--train-seed`` cannot be played (one sentence), or None, from the library's file names alone:
    a seed above 0 that no PPO policy of a layout was trained with, where the layout has seeded policies
    at all (a layout without any is left to the loaders, which name the command that trains them)."""
    if all(s == 0 for s in seeds) or all(n.partition(":")[0] in SEEDLESS for n in names):
        return None
    for lay in layouts:
        found = {0}
        for root in _library_roots(library):
            for f in (root / protocol / lay).glob("*-s*.pt"):
                tail = f.stem.rpartition("-s")[2]
                found |= {int(tail)} if tail.isdigit() else set()
        missing = [s for s in seeds if s not in found]
        if missing and len(found) > 1:
            how = (f"mesh run hidden-train --out DIR --layout {lay} --seed {missing[0]}" if lay in HIDDEN_KITCHENS
                   else f"mesh train --layout {lay} --protocol {protocol} --stage ppo --ppo-seed {missing[0]}")
            return (f"no policy on {lay} was trained with seed {missing[0]} (protocol {protocol}; the library has seeds "
                    f"{', '.join(map(str, sorted(found)))}); `{how}` trains them.")
    return None


def agent_layouts(names: list[str]) -> tuple[str, ...] | None:
    """The layouts that ``mesh evaluate --all`` plays for these names (the first that plays only on some
    layouts decides, as the registry's :func:`mesh.agents.registry.agent_layouts`), or None: any layout."""
    for name in names:
        own = AGENT_LAYOUTS.get(name.partition(":")[0])
        if own is not None:
            return own
    return None


def check_agent(name: str, option: str, layouts: list[str], protocol: str = "train",
                library: Path | None = None) -> None:
    """A usage error (one line, status 2) for an agent name that :func:`agent_problem` refuses."""
    problem = agent_problem(name, layouts, protocol, library)
    if problem:
        raise typer.BadParameter(problem, param_hint=f"'{option}'")


# ---- a study config's names, from its TOML alone (the config itself loads the engine and the registry) ----

STUDY_TOML = Path(mesh.__file__).resolve().parent / "study" / "static" / "study.toml"


def study_config_problem(config: Path | None) -> str | None:
    """Why the agents or layouts of a study config (the shipped ``study.toml``, ``config`` over it) cannot
    be (one sentence), or None, read as TOML alone: an agent name the table does not have, a layout that
    does not exist. A file that does not parse, and every other setting, are left to the config's loader."""
    try:
        raw = tomllib.loads(STUDY_TOML.read_text(encoding="utf-8"))
        if config is not None:
            raw.update(tomllib.loads(Path(config).read_text(encoding="utf-8")))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None

    def names(key: str) -> list[str]:
        value = raw.get(key)
        items = value if isinstance(value, list) else [value] if isinstance(value, str) else []
        return [v for v in items if isinstance(v, str)]

    for key in ("layouts", "pair_layouts", "tutorial_layout"):
        for name in names(key):
            if (message := unknown_layout_message(name)) is not None:
                return f"study config, {key}: {message}"
    for key in ("agents", "tutorial_agent"):
        for name in names(key):
            if name.partition(":")[0] not in AGENT_FORMS and not _other_plugins():
                return f"study config, {key}: unknown agent '{name}'; the agents are {agent_list()}."
    return None


def check_study_config(config: Path | None) -> None:
    """A usage error (one line, status 2) for a study config that :func:`study_config_problem` refuses."""
    if (why := study_config_problem(config)) is not None:
        raise typer.BadParameter(why, param_hint="'--config'")
