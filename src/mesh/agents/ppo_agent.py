"""PPO chefs from the pretrained library: ``baseline`` (PPO_BC), ``strategy:<k>`` (MESH's pi_k),
``popgen`` (the baseline fine-tuned with a population of train-split chefs) and ``baseline+1M`` (the
equal-compute control: the baseline fine-tuned with popgen's recipe and its own partner ``bc_all``,
train library only; both :mod:`mesh.learn.population_ppo`).

Files: ``src/mesh/pretrained/<protocol>/<layout>/baseline.pt``, ``strategy_<k>.pt``, ``popgen.pt``,
``baseline_plus_1m.pt`` (written by ``mesh train``; ``train_seed=s`` > 0 loads ``baseline-s<s>.pt``
and so on). One factory, :func:`ppo_factory`, makes each of these agents (and the ground-truth
experiment's PPO agents) from its file name. The agent samples from the policy's action
distribution (``greedy=True``: argmax).
"""

from __future__ import annotations

import numpy as np

from mesh.agents.registry import register
from mesh.env.agent import Agent, sample_actions
from mesh.env.layout import Layout
from mesh.env.state import GameState
from mesh.errors import MeshError
from mesh.policies import artifacts
from mesh.policies.ppo import PPOPolicy


class PPOAgent(Agent):
    """One chef in each of N games, acting from an exported PPO actor on its own 96 features."""

    name = "ppo"

    def __init__(self, policy, seed: int | None = None, greedy: bool = False, name: str | None = None):
        super().__init__(seed)
        self.policy = policy
        self.greedy = greedy
        if name:
            self.name = name

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        return self.policy.probs(self.own_obs(obs))

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        probs = self.action_probs(state, obs)
        return probs.argmax(axis=1).astype(np.int64) if self.greedy else sample_actions(probs, self.rng)


def load_ppo_policy(name: str, layout: str, protocol: str = "train", train_seed: int = 0,
                    library: artifacts.Library = None):
    """The PPO policy ``name`` (``baseline``, ``strategy_<k>``) of a layout, trained with ``train_seed``
    (read from the output library ``library`` first)."""
    file = artifacts.seeded_name(name, train_seed)
    command = None
    if int(train_seed) != 0:
        command = f"{artifacts.train_command(layout, protocol)} --stage ppo --ppo-seed {int(train_seed)}"
    path = artifacts.require(artifacts.artifact_path(protocol, layout, file, library=library), file, layout, protocol, command)
    try:
        return PPOPolicy.from_payload(artifacts.load_model(path))
    except MeshError as exc:
        raise artifacts.ArtifactError(f"'{path}' is not a MESH PPO policy ({exc}).") from None


def ppo_factory(pattern: str, name: str, index: str = "an index", fixed_protocol: str | None = None):
    """A registry factory for the library's PPO policy file ``pattern``, played as agent ``name``
    (``train_seed=s`` > 0 loads its ``-s<s>`` file; ``library=DIR`` is read before the shipped one).

    With ``{k}`` in ``pattern`` the agent takes an index: ``name:<k>`` loads ``pattern.format(k=k)``
    (``index`` says what it counts, for the error without one). ``fixed_protocol`` fixes the library
    (else the caller's ``protocol``).
    """
    def factory(layout: Layout, arg=None, seed=None, protocol: str = "train", greedy: bool = False,
                train_seed: int = 0, library: artifacts.Library = None, **kw) -> Agent:
        file, agent = pattern, name
        if "{k}" in pattern:
            if arg is None or not str(arg).isdigit():
                raise MeshError(f"agent '{name}' needs {index}, e.g. {name}:0 (got {arg!r}).")
            file, agent = pattern.format(k=int(arg)), f"{name}:{int(arg)}"
        policy = load_ppo_policy(file, layout.name, fixed_protocol or protocol, train_seed, library)
        return PPOAgent(policy, seed=seed, greedy=greedy, name=agent)
    return factory


CONTROL = "baseline+1M"
CONTROL_FILE = "baseline_plus_1m"

register("baseline", ppo_factory("baseline", "baseline"))
register(CONTROL, ppo_factory(CONTROL_FILE, CONTROL, fixed_protocol="train"))
register("popgen", ppo_factory("popgen", "popgen"))
register("strategy", ppo_factory("strategy_{k}", "strategy", index="a strategy index"), form="<k>")

__all__ = ["PPOAgent", "load_ppo_policy", "ppo_factory"]
