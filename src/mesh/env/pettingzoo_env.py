"""PettingZoo ``ParallelEnv`` over the engine: both chefs act at once.

Agents ``"player_0"`` and ``"player_1"`` (engine players 0 and 1), ``Discrete(6)`` actions
(up, down, right, left, stay, interact), ``Box`` observations: the 96 features (default) or the
lossless (H, W, 26) grid (``obs="lossless"``). Rewards: the sparse soup reward, shared, plus
``shaping_factor`` x the shaping of :mod:`mesh.env.rewards`. Episodes are truncated at ``horizon``
and never terminate (``max_cycles``, PettingZoo's name, is the same as ``horizon``). ``infos[agent]`` holds that chef's event of the step (name, code, cell, flags)
and the reward parts. See docs/observations.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from mesh.env.gym_env import (
    DEFAULT_HORIZON,
    RENDER_MODES,
    OvercookedGame,
    check_render_mode,
    observation_space,
    render_frame,
)
from mesh.env.layout import Layout
from mesh.env.rewards import CARROLL_SHAPING, Shaping
from mesh.env.state import N_ACTIONS, GameState
from mesh.errors import ActionError

AGENTS = ("player_0", "player_1")


class OvercookedParallelEnv(ParallelEnv):
    """Two-chef Overcooked as a PettingZoo parallel environment.

    ``reset(options={"state": s})`` starts from a one-game :class:`GameState` or a state dict.
    """

    metadata = {"name": "mesh_overcooked_v0", "render_modes": list(RENDER_MODES), "render_fps": 5,
                "is_parallelizable": True}

    def __init__(self, layout: Layout | str = "cramped_room", rules: str = "2019",
                 horizon: int = DEFAULT_HORIZON, obs: str = "features", shaping_factor: float = 0.0,
                 shaping: Shaping = CARROLL_SHAPING, shaping_mode: str = "own", render_mode: str | None = None,
                 max_cycles: int | None = None):
        check_render_mode(render_mode)
        if max_cycles is not None:
            if horizon not in (DEFAULT_HORIZON, max_cycles):
                raise ValueError(f"max_cycles ({max_cycles}) and horizon ({horizon}) are the same setting; give one.")
            horizon = max_cycles
        self.max_cycles = int(horizon)
        self.game = OvercookedGame(layout, rules, horizon, obs, shaping_factor, shaping, shaping_mode)
        self.layout = self.game.layout
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        # one space object per agent, returned every time (PettingZoo's API test checks identity)
        self._obs_spaces = {a: observation_space(self.layout, obs) for a in AGENTS}
        self._act_spaces = {a: spaces.Discrete(N_ACTIONS) for a in AGENTS}

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._act_spaces[self._check_agent(agent)]

    @property
    def state_now(self) -> GameState:
        """The current game (a batch of one; the engine's own arrays, do not modify)."""
        return self.game.state

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start an episode; the game is deterministic, so ``seed`` only seeds the spaces."""
        if seed is not None:
            for i, agent in enumerate(AGENTS):
                self.action_space(agent).seed(seed + i)
                self.observation_space(agent).seed(seed + i)
        obs = self.game.reset((options or {}).get("state"))
        self.agents = [] if self.game.done else list(AGENTS)
        t = int(self.game.state.t[0])
        if self.render_mode == "human":
            self.render()
        return ({a: obs[i] for i, a in enumerate(AGENTS)},
                {a: {"timestep": t} for a in AGENTS})

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Play one joint action ``{"player_0": a0, "player_1": a1}``."""
        if not self.agents:
            raise ActionError("the episode is over (no live agents); call reset() before step().")
        missing = [a for a in AGENTS if a not in actions]
        if missing:
            raise ActionError(f"step() needs an action for every agent; missing {', '.join(missing)}.")
        joint = np.array([_action(actions[a], a) for a in AGENTS], np.int64)
        obs, rewards, trunc, res = self.game.step(joint)
        infos = self.game.infos(res)
        out = ({a: obs[i] for i, a in enumerate(AGENTS)},
               {a: float(rewards[i]) for i, a in enumerate(AGENTS)},
               dict.fromkeys(AGENTS, False),
               dict.fromkeys(AGENTS, trunc),
               {a: infos[i] for i, a in enumerate(AGENTS)})
        if trunc:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return out

    def render(self) -> str | np.ndarray | None:
        return render_frame(self.layout, self.game.state, self.render_mode)

    def close(self) -> None:
        pass

    @staticmethod
    def _check_agent(agent: str) -> str:
        if agent not in AGENTS:
            raise KeyError(f"unknown agent {agent!r}; agents are {', '.join(AGENTS)}")
        return agent


def _action(value: Any, agent: str) -> int:
    a = np.asarray(value)
    if a.size != 1 or a.dtype.kind not in "iu":
        raise ActionError(f"the action of {agent} must be one integer 0..5, got {value!r}.")
    return int(a.reshape(-1)[0])


def parallel_env(**kwargs) -> OvercookedParallelEnv:
    """PettingZoo-style constructor of the parallel environment (the keywords of OvercookedParallelEnv)."""
    return OvercookedParallelEnv(**kwargs)


def env(**kwargs) -> AECEnv:
    """PettingZoo-style constructor of the turn-based (AEC) view: the parallel environment through
    PettingZoo's own ``parallel_to_aec`` (the chefs' actions are gathered, then played at once)."""
    return parallel_to_aec(parallel_env(**kwargs))


__all__ = ["OvercookedParallelEnv", "parallel_env", "env", "AGENTS"]
