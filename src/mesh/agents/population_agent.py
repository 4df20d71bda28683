"""The held-out population as one partner: game i of a batch plays with one member.

:class:`PopulationAgent` plays N games at once; game ``i`` is played by member
``members[(i // games_per_member) % M]`` (members in the population's order, see
:mod:`mesh.policies.population`). With ``games_per_member=None`` the N games are shared out in equal
blocks, ``ceil(N / M)`` per member. Actions are sampled as :class:`mesh.agents.bc_agent.BCAgent`
samples them, with the same unsticking rule, from every game's member's probabilities computed in
one batched call.
"""

from __future__ import annotations

import numpy as np

from mesh.agents.bc_agent import BCAgent
from mesh.env.layout import Layout
from mesh.env.state import GameState


def assign_games(n: int, m: int, games_per_member: int | None) -> np.ndarray:
    """(n,) member index of each of n games over m members: consecutive blocks of ``games_per_member``
    games (by default n split evenly), cycling when there are more games than blocks."""
    per = games_per_member or -(-n // m)
    return (np.arange(n) // per) % m

class PopulationAgent(BCAgent):
    """One held-out chef per game, from a :class:`mesh.policies.population.Population`."""

    name = "h_population"

    def __init__(self, population, seed: int | None = None, games_per_member: int | None = None,
                 greedy: bool = False, unstick: bool = True, stuck_steps: int = 3, name: str | None = None):
        super().__init__(population, seed=seed, greedy=greedy, unstick=unstick, stuck_steps=stuck_steps, name=name)
        self.population = population
        self.games_per_member = games_per_member
        self.game_members = np.zeros(0, np.int64)  # member index of every game of the current batch

    @property
    def members(self) -> list[str]:
        """Member names (``<trial_id>:<player>``) in order."""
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

    def action_probs(self, state: GameState, obs: np.ndarray) -> np.ndarray:
        if self.game_members.shape[0] != obs.shape[0]:
            self.game_members = self.assign(obs.shape[0])
        return self.population.probs(self.own_obs(obs), self.game_members)
