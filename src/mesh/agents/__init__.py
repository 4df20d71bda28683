"""Agents: one interface (:class:`mesh.env.agent.Agent`) for every policy, and a registry by name."""

from mesh.agents.library import load as _load
from mesh.agents.registry import agent_names, make_agent, register
from mesh.env.agent import Agent, RandomAgent, StayAgent

__all__ = ["Agent", "RandomAgent", "StayAgent", "make_agent", "register", "agent_names"]


def load(name: str, layout, protocol: str = "train", seed: int | None = None, **kwargs) -> Agent:
    """Any library agent by name without training (see :func:`mesh.agents.library.load`)."""
    return _load(name, layout, protocol=protocol, seed=seed, **kwargs)


__all__ += ["load"]
