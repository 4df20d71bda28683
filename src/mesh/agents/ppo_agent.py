"""PPO chefs from the pretrained library: ``baseline`` (PPO_BC) and ``strategy:<k>`` (MESH's pi_k).

Files: ``src/mesh/pretrained/<protocol>/<layout>/baseline.pt`` and ``strategy_<k>.pt`` (written by
``mesh train``; ``train_seed=s`` > 0 loads ``baseline-s<s>.pt`` and so on). The agent samples
from the policy's action distribution (``greedy=True``: argmax).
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


def _baseline(layout: Layout, arg=None, seed=None, protocol: str = "train", greedy: bool = False,
              train_seed: int = 0, library: artifacts.Library = None, **kw) -> Agent:
    return PPOAgent(load_ppo_policy("baseline", layout.name, protocol, train_seed, library), seed=seed, greedy=greedy,
                    name="baseline")


def _strategy(layout: Layout, arg=None, seed=None, protocol: str = "train", greedy: bool = False,
              train_seed: int = 0, library: artifacts.Library = None, **kw) -> Agent:
    if arg is None or not str(arg).isdigit():
        raise MeshError(f"agent 'strategy' needs a strategy index, e.g. strategy:0 (got {arg!r}).")
    k = int(arg)
    return PPOAgent(load_ppo_policy(f"strategy_{k}", layout.name, protocol, train_seed, library), seed=seed, greedy=greedy,
                    name=f"strategy:{k}")


def _popgen(layout: Layout, arg=None, seed=None, protocol: str = "train", greedy: bool = False,
            train_seed: int = 0, library: artifacts.Library = None, **kw) -> Agent:
    """The baseline fine-tuned with a population of train-split chefs (:mod:`mesh.learn.population_ppo`)."""
    return PPOAgent(load_ppo_policy("popgen", layout.name, protocol, train_seed, library), seed=seed, greedy=greedy,
                    name="popgen")


def _control(layout: Layout, arg=None, seed=None, protocol: str = "train", greedy: bool = False,
             train_seed: int = 0, library: artifacts.Library = None, **kw) -> Agent:
    """The equal-compute control: the baseline fine-tuned with popgen's recipe and its own partner
    ``bc_all`` (:mod:`mesh.learn.population_ppo`, ``--control``)."""
    return PPOAgent(load_ppo_policy(CONTROL_FILE, layout.name, "train", train_seed, library), seed=seed, greedy=greedy,
                    name=CONTROL)


CONTROL = "baseline+1M"
CONTROL_FILE = "baseline_plus_1m"

register("baseline", _baseline)
register(CONTROL, _control)
register("popgen", _popgen)
register("strategy", _strategy)

__all__ = ["PPOAgent", "load_ppo_policy"]
