"""Gymnasium single-agent Overcooked: the learner plays one chef, a fixed partner policy the other.

Also the small pieces both wrappers share (and that batched trainers can reuse): observation
spaces, encoding, truncation, event infos, rendering, and :class:`OvercookedGame`, one game with a
horizon. Importing this module registers the gymnasium ids (see :func:`register_envs`)::

    import gymnasium as gym
    env = gym.make("mesh.env.gym_env:mesh/Overcooked-v0", layout="counter_circuit", partner="random")
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import register, registry

from mesh.env.agent import Agent, RandomAgent, StayAgent
from mesh.env.engine import Engine, StepResult
from mesh.env.events import EVENT_NAMES, FLAG_NAMES, Events
from mesh.env.features import LOSSLESS_CHANNELS, feature_names, featurize, lossless
from mesh.env.layout import STUDY_LAYOUTS, Layout
from mesh.env.rewards import CARROLL_SHAPING, SHAPING_MODES, Shaping, player_rewards, shaping_rewards
from mesh.env.state import N_ACTIONS, GameState
from mesh.env.statedict import state_from_dict
from mesh.errors import ActionError, MeshError

OBS_KINDS = ("features", "lossless", "features_overcooked_ai")
RENDER_MODES = ("human", "ansi", "rgb_array")
DEFAULT_HORIZON = 400


# ---- observations ---------------------------------------------------------------------------------

def _cook_time_max(layout: Layout) -> float:
    return float(max(1, int(layout.cook_time.max())))


def feature_bounds(layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """Tight (low, high) float32 bounds of each of the 96 features on ``layout``."""
    names = feature_names()
    low = np.zeros(len(names), np.float32)
    high = np.ones(len(names), np.float32)
    w, h = layout.width - 1, layout.height - 1
    for k, name in enumerate(names):
        if name.endswith("_dx") or name == "partner_rel_x":
            low[k], high[k] = -w, w
        elif name.endswith("_dy") or name == "partner_rel_y":
            low[k], high[k] = -h, h
        elif name.endswith(("n_onions", "n_tomatoes")):
            high[k] = 3
        elif name.endswith("cook_time_remaining"):
            high[k] = _cook_time_max(layout)
        elif name == "self_x":
            high[k] = w
        elif name == "self_y":
            high[k] = h
    return low, high


def lossless_bounds(layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 bounds of the lossless grid (H, W, 26) on ``layout``."""
    shape = (layout.height, layout.width, len(LOSSLESS_CHANNELS))
    high = np.ones(shape, np.float32)
    for k, name in enumerate(LOSSLESS_CHANNELS):
        if name.endswith(("_in_pot", "_in_soup")):
            high[..., k] = 3
        elif name == "soup_cook_time_remaining":
            high[..., k] = _cook_time_max(layout)
    return np.zeros(shape, np.float32), high


def observation_space(layout: Layout, obs: str = "features") -> spaces.Box:
    """The Box of one chef's observation: (96,) features or the (H, W, 26) lossless grid.

    ``"features_overcooked_ai"`` (overcooked-ai's ``featurize_state``, see ``featurize(spec=...)``)
    has the same 96 slots within the same bounds as ``"features"``.
    """
    _check_obs(obs)
    low, high = lossless_bounds(layout) if obs == "lossless" else feature_bounds(layout)
    return spaces.Box(low=low, high=high, dtype=np.float32)


def encode(layout: Layout, state: GameState, obs: str = "features", horizon: int = DEFAULT_HORIZON,
           rules: str = "2019") -> np.ndarray:
    """Both chefs' observations of every game: (N, 2, 96) or (N, 2, H, W, 26), a fresh float32 array."""
    if obs == "features":
        return featurize(layout, state, rules=rules)
    if obs == "features_overcooked_ai":
        return featurize(layout, state, rules=rules, spec="overcooked_ai")
    return lossless(layout, state, horizon=horizon, rules=rules)


def truncated(state: GameState, horizon: int) -> np.ndarray:
    """(N,) bool: which games reached the horizon."""
    return state.t >= horizon


def event_info(events: Events, g: int, p: int) -> dict[str, Any]:
    """Plain-Python description of player ``p``'s event in game ``g`` of one step."""
    code = int(events.code[g, p])
    flags = int(events.flags[g, p])
    return {"event": EVENT_NAMES[code], "code": code, "cell": int(events.cell[g, p]), "flags": flags,
            "flag_names": [name for bit, name in FLAG_NAMES.items() if flags & bit]}


def _check_obs(obs: str) -> None:
    if obs not in OBS_KINDS:
        raise ValueError(f"unknown observation kind {obs!r}; choose one of {', '.join(map(repr, OBS_KINDS))}.")


# ---- rendering ------------------------------------------------------------------------------------

def check_render_mode(render_mode: str | None) -> None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"unknown render_mode {render_mode!r}; choose 'human', 'ansi', 'rgb_array' or None")


def render_frame(layout: Layout, state: GameState, render_mode: str | None) -> str | np.ndarray | None:
    """A text frame (``ansi``) or an (H, W, 3) uint8 image (``rgb_array``) of game 0, via ``mesh.env.render``.

    ``human`` prints the text frame to the terminal and returns ``None`` (the wrappers call it after
    every ``reset`` and ``step``, as Gymnasium and PettingZoo expect of that mode).
    """
    if render_mode is None:
        return None
    try:
        render = importlib.import_module("mesh.env.render")
    except ModuleNotFoundError as exc:
        if exc.name != "mesh.env.render":
            raise
        raise MeshError("rendering needs the module mesh.env.render, which this installation lacks; "
                        "use render_mode=None.") from None
    if render_mode == "ansi":
        return render.render_ascii(layout, state, 0)
    if render_mode == "human":
        print(render.render_ascii(layout, state, 0), flush=True)
        return None
    return np.asarray(render.render_png(layout, state, 0).convert("RGB"), dtype=np.uint8)


# ---- one game with a horizon ----------------------------------------------------------------------

class OvercookedGame:
    """One game with a horizon, shaping and an observation kind: the core both wrappers drive."""

    def __init__(self, layout: Layout | str = "cramped_room", rules: str = "2019",
                 horizon: int = DEFAULT_HORIZON, obs: str = "features", shaping_factor: float = 0.0,
                 shaping: Shaping = CARROLL_SHAPING, shaping_mode: str = "own"):
        _check_obs(obs)
        if shaping_mode not in SHAPING_MODES:
            raise ValueError(f"unknown shaping_mode {shaping_mode!r}; choose 'own' or 'shared'")
        if int(horizon) < 1:
            raise ValueError(f"horizon must be a positive number of steps, got {horizon}")
        self.engine = Engine(layout, rules=rules)
        self.layout = self.engine.layout
        self.rules = rules
        self.horizon = int(horizon)
        self.obs_kind = obs
        self.shaping_factor = float(shaping_factor)
        self.shaping = shaping
        self.shaping_mode = shaping_mode
        self.state = self.engine.reset(1)
        self.done = True

    def reset(self, start: GameState | dict | None = None) -> np.ndarray:
        """Start a game (the layout's start, or ``start``: a one-game GameState or a state dict)."""
        if start is None:
            self.state = self.engine.reset(1)
        elif isinstance(start, GameState):
            if start.n != 1 or start.obj.shape[1] != self.layout.n_cells:
                raise MeshError(f"a start state must be one game on layout '{self.layout.name}'.")
            self.state = start.copy()
        else:
            self.state = state_from_dict(start, self.layout)
        self.done = bool(truncated(self.state, self.horizon)[0])
        return self.observe()

    def observe(self) -> np.ndarray:
        """Both chefs' observations now: (2, ...) float32."""
        return encode(self.layout, self.state, self.obs_kind, self.horizon, self.rules)[0]

    def step(self, joint: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, StepResult]:
        """Play joint action (2,) -> (observations (2, ...), rewards (2,), truncated, a copy of the StepResult)."""
        if self.done:
            raise MeshError("the episode is over; call reset() before step().")
        res = self.engine.step(self.state, np.asarray(joint, dtype=np.int64).reshape(1, 2))
        res = StepResult(res.reward.copy(), res.events.copy())
        rewards = player_rewards(res.reward, res.events, self.shaping_factor, self.shaping, self.shaping_mode)[0]
        self.done = bool(truncated(self.state, self.horizon)[0])
        return self.observe(), rewards, self.done, res

    def infos(self, res: StepResult) -> list[dict[str, Any]]:
        """Per-chef info dicts of the step that returned ``res``."""
        dense = shaping_rewards(res.events, self.shaping)[0]
        return [dict(event_info(res.events, 0, p), sparse_reward=float(res.reward[0]),
                     shaped_reward=float(dense[p]), timestep=int(self.state.t[0])) for p in range(2)]


def _make_partner(partner: Agent | str | None) -> Agent:
    if partner is None or partner == "stay":
        return StayAgent()
    if partner == "random":
        return RandomAgent()
    if isinstance(partner, Agent):
        return partner
    raise ValueError(f"partner must be an Agent, 'stay' or 'random', got {partner!r}")


class OvercookedSingleAgentEnv(gym.Env):
    """The learner controls one chef; ``partner`` (any :class:`Agent`; default StayAgent) the other.

    ``learner_index`` is 0, 1 or ``"random"`` (drawn per episode from the env's seed; the partner's
    generator is reseeded from it too when ``reset`` gets a seed). Reward: the sparse soup reward
    plus ``shaping_factor`` x shaping (the learner's own, or both chefs' with ``shaping_mode="shared"``).
    Episodes are truncated at ``horizon``; they never terminate. ``info`` has the learner index,
    the step's events of both chefs (``events``: a list indexed by chef), and the reward parts.
    ``reset(options={"state": ..., "learner_index": ...})`` starts from a given state or chef.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 5}

    def __init__(self, layout: Layout | str = "cramped_room", rules: str = "2019",
                 horizon: int = DEFAULT_HORIZON, obs: str = "features", partner: Agent | str | None = None,
                 learner_index: int | str = 0, shaping_factor: float = 0.0,
                 shaping: Shaping = CARROLL_SHAPING, shaping_mode: str = "own", render_mode: str | None = None):
        if learner_index not in (0, 1, "random"):
            raise ValueError(f"learner_index must be 0, 1 or 'random', got {learner_index!r}")
        check_render_mode(render_mode)
        self.game = OvercookedGame(layout, rules, horizon, obs, shaping_factor, shaping, shaping_mode)
        self.layout = self.game.layout
        self.partner = _make_partner(partner)
        self.learner_index_option = learner_index
        self.learner_index = 0 if learner_index == "random" else int(learner_index)
        self.render_mode = render_mode
        self.observation_space = observation_space(self.layout, obs)
        self.action_space = spaces.Discrete(N_ACTIONS)

    @property
    def partner_index(self) -> int:
        return 1 - self.learner_index

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        options = options or {}
        if seed is not None:
            self.partner.rng = np.random.default_rng(int(self.np_random.integers(2**63)))
        index = options.get("learner_index", self.learner_index_option)
        if index == "random":
            index = int(self.np_random.integers(2))
        if index not in (0, 1):
            raise ValueError(f"learner_index must be 0, 1 or 'random', got {index!r}")
        self.learner_index = int(index)
        obs = self.game.reset(options.get("state"))
        self.partner.reset(self.layout, self.partner_index)
        if self.render_mode == "human":
            self.render()
        return obs[self.learner_index], {"learner_index": self.learner_index, "timestep": int(self.game.state.t[0])}

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action)
        if a.size != 1 or a.dtype.kind not in "iu" or not 0 <= int(a.reshape(-1)[0]) < N_ACTIONS:
            raise ActionError(f"the action must be one integer 0..5, got {action!r}.")
        state = self.game.state
        partner_obs = featurize(self.layout, state, rules=self.game.rules)
        joint = np.zeros(2, np.int64)
        joint[self.learner_index] = int(a.reshape(-1)[0])
        joint[self.partner_index] = int(self.partner.act(state, partner_obs)[0])
        obs, rewards, trunc, res = self.game.step(joint)
        self.partner.observe(joint.reshape(1, 2), res)
        infos = self.game.infos(res)
        me = self.learner_index
        info = {"learner_index": me, "events": infos, "sparse_reward": infos[me]["sparse_reward"],
                "shaped_reward": float(rewards[me] - infos[me]["sparse_reward"]),
                "joint_action": joint.tolist(), "timestep": infos[me]["timestep"]}
        if self.render_mode == "human":
            self.render()
        return obs[me], float(rewards[me]), False, trunc, info

    def render(self) -> str | np.ndarray | None:
        return render_frame(self.layout, self.game.state, self.render_mode)


# ---- registration ---------------------------------------------------------------------------------

ENV_ID = "mesh/Overcooked-v0"


def env_ids() -> list[str]:
    """The gymnasium ids :func:`register_envs` defines: the generic one and one per study layout."""
    return [ENV_ID] + [f"mesh/Overcooked-{name}-v0" for name in STUDY_LAYOUTS]


def register_envs() -> None:
    """Register the gymnasium ids (idempotent; lazy string entry points import nothing)."""
    entry = "mesh.env.gym_env:OvercookedSingleAgentEnv"
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point=entry, kwargs={"layout": "cramped_room"})
    for name in STUDY_LAYOUTS:
        env_id = f"mesh/Overcooked-{name}-v0"
        if env_id not in registry:
            register(id=env_id, entry_point=entry, kwargs={"layout": name})


register_envs()

__all__ = ["OvercookedSingleAgentEnv", "OvercookedGame", "observation_space", "feature_bounds",
           "lossless_bounds", "encode", "truncated", "event_info", "render_frame", "register_envs",
           "env_ids", "ENV_ID", "OBS_KINDS", "DEFAULT_HORIZON"]
