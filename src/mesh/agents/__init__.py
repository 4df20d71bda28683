"""Agents: one interface (:class:`mesh.agents.base.Agent`) for every policy, and a registry by name."""

from mesh.agents.base import Agent, RandomAgent, StayAgent
from mesh.agents.registry import agent_names, make_agent, register

__all__ = ["Agent", "RandomAgent", "StayAgent", "make_agent", "register", "agent_names"]
