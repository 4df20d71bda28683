"""The pretrained agent library by name: ``bc_all``, ``h_proxy``, ``h_all``, ``bc:<k>``.

Models are read from ``src/mesh/pretrained/<protocol>/<layout>/<name>.pt`` (see
:mod:`mesh.learn.artifacts`); a missing one raises :class:`mesh.errors.ArtifactError` naming the
command that makes it. ``h_all`` is the ``all`` protocol's ``bc_all`` (the paper's human-(ALL)
proxy) whatever protocol is asked for. :func:`load` gives any registered agent (also the PPO
agents other modules register) without training.
"""

from __future__ import annotations

from mesh.agents.base import Agent
from mesh.agents.bc_agent import BCAgent
from mesh.agents.registry import make_agent, register
from mesh.env.layout import Layout, load_layout
from mesh.errors import MeshError
from mesh.learn import artifacts


def load_bc_policy(name: str, layout: str, protocol: str = "train"):
    """The BC policy ``name`` (``bc_all``, ``h_proxy``, ``bc_<k>``) of a layout from the library."""
    from mesh.learn.bc import BCPolicy

    path = artifacts.require(artifacts.artifact_path(protocol, layout, name), name, layout, protocol)
    return BCPolicy.load(path)


def _bc_factory(model: str, fixed_protocol: str | None = None):
    def factory(layout: Layout, arg=None, seed=None, protocol: str = "train", greedy: bool = False,
                unstick: bool = True, **kw) -> Agent:
        proto = fixed_protocol or protocol
        return BCAgent(load_bc_policy(model, layout.name, proto), seed=seed, greedy=greedy, unstick=unstick,
                       name=model if fixed_protocol is None else "h_all")
    return factory


def _bc_k_factory(layout: Layout, arg=None, seed=None, protocol: str = "train", greedy: bool = False,
                  unstick: bool = True, **kw) -> Agent:
    if arg is None or not str(arg).isdigit():
        raise MeshError(f"agent 'bc' needs a strategy index, e.g. bc:0 (got {arg!r}).")
    name = f"bc_{int(arg)}"
    return BCAgent(load_bc_policy(name, layout.name, protocol), seed=seed, greedy=greedy, unstick=unstick,
                   name=f"bc:{int(arg)}")


register("bc_all", _bc_factory("bc_all"))
register("h_proxy", _bc_factory("h_proxy"))
register("h_all", _bc_factory("bc_all", fixed_protocol="all"))
register("bc", _bc_k_factory)


def load(name: str, layout: Layout | str, protocol: str = "train", seed: int | None = None, **kwargs) -> Agent:
    """Any library agent by name (``bc_all``, ``h_proxy``, ``h_all``, ``bc:<k>``, ``baseline``, ...)."""
    artifacts.check_protocol(protocol)
    lay = load_layout(layout) if isinstance(layout, str) else layout
    return make_agent(name, lay, seed=seed, protocol=protocol, **kwargs)


__all__ = ["load", "load_bc_policy", "BCAgent"]
