"""The pretrained agent library by name: ``bc_all``, ``h_proxy``, ``h_all``, ``bc:<k>``,
``h_chef:<trial_id>:<player>`` and ``h_population``.

Models are read from ``src/mesh/pretrained/<protocol>/<layout>/<name>.pt`` (see
:mod:`mesh.policies.artifacts`); a missing one raises :class:`mesh.errors.ArtifactError` naming the
command that makes it. ``h_all`` is the ``all`` protocol's ``bc_all`` (the paper's human-(ALL)
proxy) whatever protocol is asked for. ``h_chef:<trial_id>:<player>`` is one member of the held-out
population (:mod:`mesh.policies.population`) and ``h_population`` all of them, one per game
(:class:`mesh.agents.members.PopulationAgent`); both come from the train library whatever
protocol is asked for (under ``all`` the other models have seen these people). :func:`load` gives any registered agent (also the PPO
agents other modules register) without training.
"""

from __future__ import annotations

from mesh.agents.bc_agent import BCAgent
from mesh.agents.members import PopulationAgent
from mesh.agents.registry import make_agent, register
from mesh.env.agent import Agent
from mesh.env.layout import Layout, load_layout
from mesh.errors import MeshError
from mesh.policies import artifacts
from mesh.policies.bc import BCPolicy
from mesh.policies.population import load_population


def load_bc_policy(name: str, layout: str, protocol: str = "train", library: artifacts.Library = None):
    """The BC policy ``name`` (``bc_all``, ``h_proxy``, ``bc_<k>``) of a layout from the library (the
    output library ``library`` first)."""
    path = artifacts.require(artifacts.artifact_path(protocol, layout, name, library=library), name, layout, protocol)
    return BCPolicy.load(path)


def _bc_factory(model: str, fixed_protocol: str | None = None):
    def factory(layout: Layout, arg=None, seed=None, protocol: str = "train", greedy: bool = False,
                unstick: bool = True, library: artifacts.Library = None, **kw) -> Agent:
        proto = fixed_protocol or protocol
        return BCAgent(load_bc_policy(model, layout.name, proto, library), seed=seed, greedy=greedy, unstick=unstick,
                       name=model if fixed_protocol is None else "h_all")
    return factory


def _bc_k_factory(layout: Layout, arg=None, seed=None, protocol: str = "train", greedy: bool = False,
                  unstick: bool = True, library: artifacts.Library = None, **kw) -> Agent:
    if arg is None or not str(arg).isdigit():
        raise MeshError(f"agent 'bc' needs a strategy index, e.g. bc:0 (got {arg!r}).")
    name = f"bc_{int(arg)}"
    return BCAgent(load_bc_policy(name, layout.name, protocol, library), seed=seed, greedy=greedy, unstick=unstick,
                   name=f"bc:{int(arg)}")


def _h_chef_factory(layout: Layout, arg=None, seed=None, greedy: bool = False, unstick: bool = True,
                    library: artifacts.Library = None, **kw) -> Agent:
    pop = load_population(layout.name, library)
    if not arg:
        raise MeshError("agent 'h_chef' needs a member, e.g. "
                        f"h_chef:{pop.names[0] if len(pop) else '<trial_id>:<player>'}.")
    return BCAgent(pop.member_policy(pop.index(str(arg))), seed=seed, greedy=greedy, unstick=unstick,
                   name=f"h_chef:{arg}")


def _h_population_factory(layout: Layout, arg=None, seed=None, greedy: bool = False, unstick: bool = True,
                          games_per_member: int | None = None, library: artifacts.Library = None, **kw) -> Agent:
    return PopulationAgent(load_population(layout.name, library), seed=seed, games_per_member=games_per_member,
                           greedy=greedy, unstick=unstick, name="h_population")


register("bc_all", _bc_factory("bc_all"))
register("h_proxy", _bc_factory("h_proxy"))
register("h_all", _bc_factory("bc_all", fixed_protocol="all"))
register("bc", _bc_k_factory, form="<k>")
register("h_chef", _h_chef_factory, form="<trial_id>:<player>")
register("h_population", _h_population_factory)


def load(name: str, layout: Layout | str, protocol: str = "train", seed: int | None = None,
         library: artifacts.Library = None, **kwargs) -> Agent:
    """Any library agent by name (``bc_all``, ``h_proxy``, ``h_all``, ``bc:<k>``, ``h_chef:<trial>:<p>``,
    ``h_population``, ``baseline``, ...); its files are read from the output library ``library`` first
    (e.g. a ``mesh train --out DIR`` library; None: the default one), then from the shipped one."""
    artifacts.check_protocol(protocol)
    lay = load_layout(layout) if isinstance(layout, str) else layout
    return make_agent(name, lay, seed=seed, protocol=protocol, library=library, **kwargs)


__all__ = ["load", "load_bc_policy", "BCAgent"]
