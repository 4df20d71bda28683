"""Several policies as one partner: one member per game (:class:`PopulationAgent`), or their average
(:class:`MixtureAgent`).

:class:`PopulationAgent` plays N games at once; game ``i`` is played by member
``(i // games_per_member) % M`` (with ``games_per_member=None`` the N games are shared out in equal
blocks, ``ceil(N / M)`` per member). Its members are

* a :class:`mesh.policies.population.Population` (``h_population``, the held-out BC chefs, members
  named ``<trial_id>:<player>``; every game's probabilities in one batched call), or
* a :class:`PolicyPool`: separate policies of any kind with names and style labels (the
  ground-truth partners' PPO actors, ``gt:<split>``).

Actions are sampled as :class:`mesh.agents.bc_agent.BCAgent` samples them, with its unsticking rule
where ``unstick`` is on (the BC population; a pool of PPO partners plays with it off). The agent
offers the population interface the evaluation reads (``population``, ``games_per_member``,
``game_members``, ``game_member_names``), so ``mesh evaluate`` splits its games by member.
"""

from __future__ import annotations

import numpy as np

from mesh.agents.bc_agent import BCAgent
from mesh.env.agent import Agent, sample_actions
from mesh.env.layout import Layout
from mesh.env.state import GameState


def assign_games(n: int, m: int, games_per_member: int | None) -> np.ndarray:
    """(n,) member index of each of n games over m members: consecutive blocks of ``games_per_member``
    games (by default n split evenly), cycling when there are more games than blocks."""
    per = games_per_member or -(-n // m)
    return (np.arange(n) // per) % m


class PolicyPool:
    """Separate member policies (``policies[j].probs(obs (n, 96)) -> (n, 6)``) with names and labels.

    ``members`` are ``(name, 0)`` pairs, the shape of a :class:`mesh.policies.population.Population`'s
    ``(trial_id, player)`` members, so the evaluation's per-partner rows read both alike.
    """

    def __init__(self, policies: list, names: list[str], labels: list[int] | None = None):
        if not policies or len(policies) != len(names):
            raise ValueError(f"a pool needs one name per policy, got {len(policies)} policies and {len(names)} names")
        self.policies = policies
        self.members = [(str(n), 0) for n in names]
        self.labels = list(labels or [0] * len(names))

    def __len__(self) -> int:
        return len(self.members)

    @property
    def names(self) -> list[str]:
        return [m for m, _ in self.members]

    def probs(self, obs: np.ndarray, member: np.ndarray) -> np.ndarray:
        """(N, 6) probabilities of member ``member[n]`` on observation row ``obs[n]``, each member's rows
        in one call of its policy."""
        out = np.empty((obs.shape[0], 6))
        for j in np.unique(member):
            rows = np.flatnonzero(member == j)
            out[rows] = self.policies[j].probs(obs[rows])
        return out


class PopulationAgent(BCAgent):
    """One member per game, from a :class:`mesh.policies.population.Population` or a :class:`PolicyPool`."""

    name = "population"

    def __init__(self, population, seed: int | None = None, games_per_member: int | None = None,
                 greedy: bool = False, unstick: bool = True, stuck_steps: int = 3, name: str | None = None):
        super().__init__(population, seed=seed, greedy=greedy, unstick=unstick, stuck_steps=stuck_steps, name=name)
        self.population = population
        self.games_per_member = games_per_member
        self.game_members = np.zeros(0, np.int64)  # member index of every game of the current batch

    @property
    def members(self) -> list[str]:
        """Member names in order."""
        return self.population.names

    def assign(self, n: int) -> np.ndarray:
        """(n,) member index of each of n games."""
        return assign_games(n, len(self.population), self.games_per_member)

    def reset(self, layout: Layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self.game_members = self.assign(self.n)

    @property
    def game_member_names(self) -> list[str]:
        """The member each game of the current batch plays with."""
        names = self.members
        return [names[i] for i in self.game_members]

    @property
    def game_labels(self) -> np.ndarray:
        """The style label of every game's member (members with labels: a :class:`PolicyPool`)."""
        return np.asarray(self.population.labels, np.int64)[self.game_members]

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        if self.game_members.shape[0] != obs.shape[0]:
            self.game_members = self.assign(obs.shape[0])
        return self.population.probs(self.own_obs(obs), self.game_members)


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


__all__ = ["PopulationAgent", "PolicyPool", "MixtureAgent", "assign_games"]
