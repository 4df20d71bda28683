"""Agents by name: ``make_agent("random", layout)``; other modules register more names.

Names with a prefix (``bc:<k>``, ``strategy:<k>``) are resolved by the factory registered for the
prefix (``bc``, ``strategy``), which receives the part after the colon.

Plugins: the library's agent modules (:data:`_PLUGINS`) and every module declared as an entry point
of the group ``mesh.agents`` (``[project.entry-points."mesh.agents"]`` in pyproject.toml, e.g. the
ground-truth experiment's agents) are imported before a name is looked up; each registers its names
with :func:`register`. A plugin whose module is not installed is skipped.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from importlib.metadata import entry_points

from mesh.env.agent import Agent, RandomAgent, StayAgent
from mesh.env.layout import Layout
from mesh.errors import ArtifactError, MeshError

Factory = Callable[..., Agent]
_FORMS: dict[str, str] = {}  # name -> what follows its colon, for the names that take an argument
_FACTORIES: dict[str, Factory] = {
    "random": lambda layout, arg=None, seed=None, **kw: RandomAgent(seed=seed),
    "stay": lambda layout, arg=None, seed=None, **kw: StayAgent(seed=seed),
}
# The library's modules that register further agents when imported; more come as entry points.
_PLUGINS = ("mesh.agents.scripted", "mesh.agents.library", "mesh.agents.ppo_agent", "mesh.agents.moe",
            "mesh.agents.adaptive")
ENTRY_POINTS = "mesh.agents"  # entry-point group of agent plugins: name = "module" (it registers on import)


class UnknownAgentError(MeshError):
    """An agent name is not known."""


_LAYOUTS: dict[str, tuple[str, ...]] = {}  # names that play only on some layouts (``--all`` means those)


def register(name: str, factory: Factory, form: str | None = None, layouts: tuple[str, ...] | None = None) -> None:
    """Make ``make_agent(name or name:arg, layout, ...)`` call ``factory(layout, arg, seed=..., **kw)``;
    ``form`` says what follows the colon (``<k>``; ``[<epsilon>]`` where it may be left out);
    ``layouts``: the only layouts the agent plays on (``mesh evaluate --all`` then plays those)."""
    _FACTORIES[name] = factory
    if form is not None:
        _FORMS[name] = form
    else:
        _FORMS.pop(name, None)
    if layouts is not None:
        _LAYOUTS[name] = tuple(layouts)


def agent_layouts(name: str) -> tuple[str, ...] | None:
    """The layouts an agent name was registered for, or None (it plays on any layout)."""
    _load_plugins()
    return _LAYOUTS.get(name.partition(":")[0])


@functools.cache
def plugin_modules() -> tuple[str, ...]:
    """The modules that register agents: the library's, then those of the ``mesh.agents`` entry points
    (read once per process)."""
    return (*_PLUGINS, *(ep.module for ep in entry_points(group=ENTRY_POINTS)))


def _load_plugins() -> None:
    for mod in plugin_modules():
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:  # the plugin (or its package) is not installed here: skipped
            if exc.name != mod and not mod.startswith(f"{exc.name}."):
                raise


def agent_names() -> list[str]:
    _load_plugins()
    return sorted(_FACTORIES)


def agent_forms() -> dict[str, str | None]:
    """Every registered name with what follows its colon (None: nothing)."""
    _load_plugins()
    return {name: _FORMS.get(name) for name in sorted(_FACTORIES)}


def spelled_names() -> str:
    """The names as a user types them: ``baseline, bc:<k>, ..., greedy[:<epsilon>], ..., strategy:<k>``."""
    return ", ".join(name if form is None else f"{name}[:{form[1:-1]}]" if form.startswith("[") else f"{name}:{form}"
                     for name, form in agent_forms().items())


ACTION_RULES = ("sample", "argmax")
# One action rule for every learned agent unless a caller asks otherwise: sampling from the policy,
# as the PPO policies were trained and as Carroll et al. evaluate them (argmax can lock two
# deterministic chefs into a loop); `mesh evaluate --action-rule argmax` gives the other.
DEFAULT_ACTION_RULE = "sample"


def check_action_rule(rule: str) -> str:
    """``rule`` if it is ``sample`` or ``argmax``, else a one-sentence :class:`MeshError`."""
    if rule not in ACTION_RULES:
        raise MeshError(f"unknown action rule '{rule}'; use sample or argmax.")
    return rule


def make_agent(name: str, layout: Layout, seed: int | None = None, action_rule: str | None = None,
               **kwargs) -> Agent:
    """An agent by name, e.g. ``random``, ``stay``, ``greedy``, ``bc_all``, ``strategy:1``.

    ``action_rule`` (``sample`` or ``argmax``) sets how a learned agent turns its action
    distribution into actions: PPO and BC agents get ``greedy``, the MoE agents their mixture rule.
    """
    _load_plugins()
    if action_rule is not None:
        check_action_rule(action_rule)
        kwargs["action_rule"] = action_rule
        kwargs.setdefault("greedy", action_rule == "argmax")
    base, _, arg = name.partition(":")
    factory = _FACTORIES.get(base)
    if factory is None:
        raise UnknownAgentError(f"unknown agent '{name}'; the agents are {spelled_names()}.")
    try:
        return factory(layout, arg or None, seed=seed, **kwargs)
    except FileNotFoundError as exc:
        raise ArtifactError(f"agent '{name}' needs a file that is missing ({exc.filename}).") from None
