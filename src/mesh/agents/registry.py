"""Agents by name: ``make_agent("random", layout)``; other modules register more names.

Names with a prefix (``bc:<k>``, ``strategy:<k>``) are resolved by the factory registered for the
prefix (``bc``, ``strategy``), which receives the part after the colon.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from mesh.agents.base import Agent, RandomAgent, StayAgent
from mesh.env.layout import Layout
from mesh.errors import ArtifactError, MeshError

Factory = Callable[..., Agent]
_FACTORIES: dict[str, Factory] = {
    "random": lambda layout, arg=None, seed=None, **kw: RandomAgent(seed=seed),
    "stay": lambda layout, arg=None, seed=None, **kw: StayAgent(seed=seed),
}
# Modules that register further agents when imported (missing ones are skipped).
_PLUGINS = ("mesh.agents.scripted", "mesh.agents.library", "mesh.agents.ppo_agent", "mesh.agents.moe")


class UnknownAgentError(MeshError):
    """An agent name is not known."""


def register(name: str, factory: Factory) -> None:
    """Make ``make_agent(name or name:arg, layout, ...)`` call ``factory(layout, arg, seed=..., **kw)``."""
    _FACTORIES[name] = factory


def _load_plugins() -> None:
    for mod in _PLUGINS:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


def agent_names() -> list[str]:
    _load_plugins()
    return sorted(_FACTORIES)


def make_agent(name: str, layout: Layout, seed: int | None = None, **kwargs) -> Agent:
    """An agent by name, e.g. ``random``, ``stay``, ``greedy``, ``bc_all``, ``strategy:1``."""
    _load_plugins()
    base, _, arg = name.partition(":")
    factory = _FACTORIES.get(base)
    if factory is None:
        raise UnknownAgentError(f"unknown agent '{name}'; known agents: {', '.join(sorted(_FACTORIES))}.")
    try:
        return factory(layout, arg or None, seed=seed, **kwargs)
    except FileNotFoundError as exc:
        raise ArtifactError(f"agent '{name}' needs a file that is missing ({exc.filename}).") from None
