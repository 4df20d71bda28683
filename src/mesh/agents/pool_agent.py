"""A pool of partner policies as one partner: game i of a batch plays with one member.

:class:`PoolAgent` is to policies of any kind (here the ground-truth partners' PPO actors) what
:class:`mesh.agents.population_agent.PopulationAgent` is to the held-out BC chefs: game ``i`` plays
member ``(i // games_per_member) % M`` (``games_per_member=None``: equal blocks), every member's
probabilities come from its own policy on its games' rows, and actions are sampled (or argmax'd).
It offers the population interface the evaluation reads (``population``, ``games_per_member``,
``game_members``, ``game_member_names``), so ``mesh evaluate`` splits its games by member.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesh.agents.population_agent import assign_games
from mesh.env.agent import Agent, sample_actions
from mesh.env.layout import Layout
from mesh.env.state import GameState


@dataclass
class PoolMembers:
    """The members' names (as ``(name, 0)`` pairs, the population's ``members`` shape) and labels."""

    members: list[tuple[str, int]]
    labels: list[int]

    def __len__(self) -> int:
        return len(self.members)

    @property
    def names(self) -> list[str]:
        return [m for m, _ in self.members]


class PoolAgent(Agent):
    """One member policy per game; ``policies[j].probs(obs (n, 96)) -> (n, 6)``."""

    name = "pool"

    def __init__(self, policies: list, names: list[str], labels: list[int] | None = None,
                 seed: int | None = None, games_per_member: int | None = None, greedy: bool = False,
                 name: str | None = None):
        super().__init__(seed)
        if not policies or len(policies) != len(names):
            raise ValueError(f"a pool needs one name per policy, got {len(policies)} policies and {len(names)} names")
        self.policies = policies
        self.population = PoolMembers([(str(n), 0) for n in names], list(labels or [0] * len(names)))
        self.games_per_member = games_per_member
        self.greedy = greedy
        self.game_members = np.zeros(0, np.int64)
        if name:
            self.name = name

    def assign(self, n: int) -> np.ndarray:
        """(n,) member index of each of n games."""
        return assign_games(n, len(self.policies), self.games_per_member)

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self.game_members = self.assign(self.n)

    @property
    def game_member_names(self) -> list[str]:
        names = self.population.names
        return [names[i] for i in self.game_members]

    @property
    def game_labels(self) -> np.ndarray:
        """The style label of every game's member."""
        return np.asarray(self.population.labels, np.int64)[self.game_members]

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        own = self.own_obs(obs)
        if self.game_members.shape[0] != own.shape[0]:
            self.game_members = self.assign(own.shape[0])
        out = np.empty((own.shape[0], 6))
        for j in np.unique(self.game_members):
            rows = np.flatnonzero(self.game_members == j)
            out[rows] = self.policies[j].probs(own[rows])
        return out

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        probs = self.action_probs(state, obs)
        return probs.argmax(axis=1).astype(np.int64) if self.greedy else sample_actions(probs, self.rng)


class MixtureAgent(Agent):
    """The average of several policies' action distributions (a class's human model in a belief)."""

    name = "mixture"

    def __init__(self, policies: list, seed: int | None = None, name: str | None = None):
        super().__init__(seed)
        self.policies = policies
        if name:
            self.name = name

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        own = self.own_obs(obs)
        return np.mean([p.probs(own) for p in self.policies], axis=0)

    def act(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        return sample_actions(self.action_probs(state, obs), self.rng)


__all__ = ["PoolAgent", "PoolMembers", "MixtureAgent"]
