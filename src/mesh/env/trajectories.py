"""Episodes to and from overcooked-ai's JSON trajectory format.

overcooked-ai writes trajectories with ``AgentEvaluator.save_traj_as_json`` and reads them with
``load_traj_from_json``: one JSON object whose lists hold one entry per episode::

    {"ep_states": [[state dict, ...]], "ep_actions": [[[a0, a1], ...]], "ep_rewards": [[r, ...]],
     "ep_dones": [[false, ..., true]], "ep_returns": [R], "ep_lengths": [T],
     "mdp_params": [{"layout_name": ..., "terrain": ..., ...}], "env_params": [{"horizon": ..., ...}]}

A state dict is ``OvercookedState.to_dict`` (:func:`mesh.env.statedict.state_to_dict`); an action
is ``[dx, dy]`` for a move, ``[0, 0]`` for stay, ``"interact"``; a reward is the step's sparse
reward of both chefs. An episode has as many states as actions: state k is the state *before*
joint action k (overcooked-ai drops the state after the last action).

Here an episode is an :class:`Episode`. Export writes the layout by its overcooked-ai name
(``counter_circuit`` is ``counter_circuit_o_1order`` there) with its terrain, start cells and
orders, and marks 2019-rules episodes with ``"old_dynamics": true`` (current overcooked-ai's
option for the older rules). overcooked-ai 1.1.0 ignores that flag and replays every file under its
own, newer rules, so exporting 2019-rules episodes warns (:class:`RulesWarning`): a chained replay
there diverges from the recorded states and scores differently. Import reads any file of that
format: a layout named like a shipped one is that layout (if the terrain agrees), any other is
built from ``terrain`` and ``start_player_positions``.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mesh.env.engine import Engine
from mesh.env.features import featurize
from mesh.env.layout import LAYOUT_ALIASES, Layout, layout_from_grid, layout_names, load_layout
from mesh.env.state import GameState
from mesh.env.statedict import _orders_dict, state_from_dict, state_to_dict
from mesh.errors import MeshError
from mesh.paths import atomic_write_text

# overcooked-ai's name of each shipped layout whose name differs there.
OVERCOOKED_AI_NAMES = {"counter_circuit": "counter_circuit_o_1order"}
_MOVES = ((0, -1), (0, 1), (1, 0), (-1, 0), (0, 0))
_ACTION_INDEX = {m: i for i, m in enumerate(_MOVES)}
TRAJ_KEYS = ("ep_states", "ep_actions", "ep_rewards", "ep_dones", "ep_returns", "ep_lengths", "mdp_params",
             "env_params")


_RECIPE_KEYS = ("start_all_orders", "start_bonus_orders", "order_bonus", "recipe_values", "recipe_times",
                "cook_time", "onion_time", "tomato_time", "onion_value", "tomato_value")


class TrajectoryError(MeshError):
    """A trajectory file is malformed or does not fit its layout."""


class RulesWarning(UserWarning):
    """Episodes exported under rules that the reader (overcooked-ai 1.1.0) does not replay."""


RULES_WARNING = ("{n} of the exported episodes follow the 2019 rules, but overcooked-ai 1.1.0 ignores their "
                 "'old_dynamics' flag and replays them under its own, newer rules, so their states and "
                 "returns will not reproduce there (`mesh bench overcooked_ai_compat --trajectory FILE` in a "
                 "checkout shows by how much).")


@dataclass
class Episode:
    """One game: T states (state k before joint action k), T joint actions, T sparse rewards."""

    layout: Layout
    states: GameState  # a batch of T rows, in time order
    actions: np.ndarray  # (T, 2) ints 0..5
    rewards: np.ndarray  # (T,) float, the sparse reward of each step (both chefs together)
    rules: str = "new"
    horizon: int | None = None

    def __post_init__(self) -> None:
        self.actions = np.asarray(self.actions, dtype=np.int64).reshape(-1, 2)
        self.rewards = np.asarray(self.rewards, dtype=np.float64).reshape(-1)
        if not (self.states.n == self.actions.shape[0] == self.rewards.shape[0]):
            raise TrajectoryError(f"an episode needs as many states as actions and rewards, got "
                                  f"{self.states.n}, {self.actions.shape[0]} and {self.rewards.shape[0]}.")
        if self.actions.size and (self.actions.min() < 0 or self.actions.max() > 5):
            raise TrajectoryError("actions must be integers 0..5.")
        if self.rules not in ("2019", "new"):
            raise TrajectoryError(f"unknown rules {self.rules!r}; choose '2019' or 'new'.")

    @property
    def length(self) -> int:
        return int(self.actions.shape[0])


def episode_from_trial(trial) -> Episode:
    """A recorded 2019 trial (:class:`mesh.data.trials.Trial`) as an episode (rewards 20 per soup)."""
    return Episode(trial.layout_obj, trial.states.select(np.arange(trial.n_steps)), trial.actions,
                   trial.recorded_reward.astype(np.float64) * 4, rules="2019", horizon=None)


def play_episode(layout: Layout | str, agents, steps: int = 400, rules: str = "new") -> Episode:
    """Play one game of ``steps`` steps with two agents (``mesh.agents`` objects) and record it.

    ``agents[i]`` plays chef i and sees the default 96 features (as in :mod:`mesh.evaluate`).
    """
    eng = Engine(load_layout(layout) if isinstance(layout, str) else layout, rules=rules)
    lay = eng.layout
    state = eng.reset(1)
    for i, agent in enumerate(agents):
        agent.reset(lay, np.array([i]))
    seen, actions, rewards = [], np.zeros((steps, 2), np.int64), np.zeros(steps)
    for k in range(steps):
        seen.append(state.copy())
        obs = featurize(lay, state, rules=rules)
        actions[k] = [int(agent.act(state, obs)[0]) for agent in agents]
        res = eng.step(state, actions[k][None, :])
        rewards[k] = float(res.reward[0])
        for agent in agents:
            agent.observe(actions[k][None, :], res)
    states = GameState.concat(seen) if seen else GameState.empty(0, lay.n_cells)
    return Episode(lay, states, actions, rewards, rules=rules, horizon=steps)


def _action_json(a: int) -> Any:
    return "interact" if a == 5 else list(_MOVES[a])


def _mdp_params(layout: Layout, rules: str) -> dict:
    rows = [list(row.replace("1", " ").replace("2", " ")) for row in layout.grid]
    params = {
        "layout_name": OVERCOOKED_AI_NAMES.get(layout.name, layout.name),
        "terrain": rows,
        "start_player_positions": [list(layout.xy(c)) for c in layout.start_cells],
        "start_bonus_orders": _orders_dict(layout.bonus_orders),
        "rew_shaping_params": None,
        "start_all_orders": _orders_dict(layout.orders),
    }
    # Recipe settings only where they are not overcooked-ai's defaults (20 points, 20 ticks, bonus
    # x2): the five shipped layouts need none, and overcooked-ai's from_layout_name(**mdp_params)
    # takes any given as overrides of its layout file (which may hold conflicting settings).
    def num(v: float) -> int | float:
        return int(v) if float(v).is_integer() else float(v)

    bonus = set(layout.bonus_orders)
    values = [num(layout.soup_value[a, b] / (layout.order_bonus if (a, b) in bonus else 1)) for a, b in layout.orders]
    times = [int(layout.cook_time[a, b]) for a, b in layout.orders]
    if any(v != 20 for v in values):
        params["recipe_values"] = values
    if any(t != 20 for t in times):
        params["recipe_times"] = times
    if layout.order_bonus != 2:
        params["order_bonus"] = num(layout.order_bonus)
    if rules == "2019":
        params["old_dynamics"] = True
    return params


def to_overcooked_ai(episodes: list[Episode]) -> dict:
    """The trajectory dict (JSON-ready) of ``episodes``, in overcooked-ai's format.

    Warns (:class:`RulesWarning`) when any episode follows the 2019 rules, which overcooked-ai
    1.1.0 does not replay.
    """
    _warn_old_rules(episodes)
    return _trajectory_dict(episodes)


def _warn_old_rules(episodes: list[Episode]) -> None:
    old = sum(ep.rules == "2019" for ep in episodes)
    if old:
        warnings.warn(RULES_WARNING.format(n=old), RulesWarning, stacklevel=3)  # at the exporting caller


def _trajectory_dict(episodes: list[Episode]) -> dict:
    out: dict[str, list] = {k: [] for k in TRAJ_KEYS}
    for ep in episodes:
        T = ep.length
        out["ep_states"].append([state_to_dict(ep.states, ep.layout, k) for k in range(T)])
        out["ep_actions"].append([[_action_json(int(a)) for a in joint] for joint in ep.actions])
        rewards = [int(r) if float(r).is_integer() else float(r) for r in ep.rewards]
        out["ep_rewards"].append(rewards)
        out["ep_dones"].append([k == T - 1 for k in range(T)])
        out["ep_returns"].append(sum(rewards))
        out["ep_lengths"].append(T)
        out["mdp_params"].append(_mdp_params(ep.layout, ep.rules))
        horizon = ep.horizon if ep.horizon is not None else int(ep.states.t[-1]) + 1 if T else 0
        out["env_params"].append({"start_state_fn": None, "horizon": horizon, "info_level": 0,
                                  "_variable_mdp": True})
    return out


def save_overcooked_ai(path: str | Path, episodes: list[Episode]) -> Path:
    """Write ``episodes`` as an overcooked-ai JSON trajectory file (atomically); warns like
    :func:`to_overcooked_ai` about 2019-rules episodes."""
    _warn_old_rules(episodes)
    return atomic_write_text(Path(path), json.dumps(_trajectory_dict(episodes)))


def _layout_from_params(params: dict, where: str) -> Layout:
    if not isinstance(params, dict) or not isinstance(params.get("layout_name"), str):
        raise TrajectoryError(f"{where}: mdp_params needs a 'layout_name'.")
    name = params["layout_name"]
    ours = {v: k for k, v in OVERCOOKED_AI_NAMES.items()}.get(name, LAYOUT_ALIASES.get(name, name))
    terrain, starts = params.get("terrain"), params.get("start_player_positions")
    spec: dict[str, Any] = {}
    for key in _RECIPE_KEYS:
        if params.get(key) is not None:
            spec[key] = params[key]
    if terrain is None:
        if ours not in layout_names():
            raise TrajectoryError(f"{where}: layout '{name}' is not shipped here and mdp_params has no terrain.")
        return load_layout(ours)
    try:
        rows = [list("".join(row)) for row in terrain]
        for p, (x, y) in enumerate(starts):
            rows[int(y)][int(x)] = str(p + 1)
        grid = ["".join(r) for r in rows]
    except (TypeError, ValueError, IndexError):
        raise TrajectoryError(f"{where}: mdp_params has a malformed terrain or start_player_positions.") from None
    built = layout_from_grid(grid, ours, **spec)
    if ours in layout_names():  # the shipped layout when it is the same kitchen with the same orders
        shipped = load_layout(ours)
        if (shipped.grid == built.grid and set(shipped.orders) == set(built.orders)
                and set(shipped.bonus_orders) == set(built.bonus_orders)
                and np.array_equal(shipped.soup_value, built.soup_value)
                and np.array_equal(shipped.cook_time, built.cook_time)):
            return shipped
    return built


def _action_index(a: Any, where: str) -> int:
    if isinstance(a, str) and a.lower() == "interact":
        return 5
    try:
        return _ACTION_INDEX[tuple(int(v) for v in a)]
    except (TypeError, ValueError, KeyError):
        raise TrajectoryError(f"{where}: unknown action {a!r}.") from None


def from_overcooked_ai(traj: dict) -> list[Episode]:
    """The episodes of an overcooked-ai trajectory dict (as ``json.load`` gives it)."""
    if not isinstance(traj, dict) or not isinstance(traj.get("ep_states"), list):
        raise TrajectoryError("an overcooked-ai trajectory is a JSON object with an 'ep_states' list.")
    n = len(traj["ep_states"])
    for key in ("ep_actions", "mdp_params"):
        if not isinstance(traj.get(key), list) or len(traj[key]) != n:
            raise TrajectoryError(f"the trajectory's '{key}' must list one entry per episode ({n}).")
    episodes = []
    for e in range(n):
        where = f"episode {e}"
        params = traj["mdp_params"][e]
        layout = _layout_from_params(params, where)
        dicts, acts = traj["ep_states"][e], traj["ep_actions"][e]
        if len(dicts) != len(acts):
            raise TrajectoryError(f"{where} has {len(dicts)} states and {len(acts)} actions; they must match.")
        rewards = (traj.get("ep_rewards") or [None] * n)[e]
        if rewards is None:
            rewards = [0.0] * len(acts)
        if len(rewards) != len(acts):
            raise TrajectoryError(f"{where} has {len(rewards)} rewards for {len(acts)} actions.")
        states = [state_from_dict(d, layout) for d in dicts]
        actions = np.array([[_action_index(a, f"{where}, step {k}") for a in joint] for k, joint in enumerate(acts)],
                           dtype=np.int64).reshape(-1, 2)
        env = (traj.get("env_params") or [{}] * n)[e] or {}
        horizon = env.get("horizon")
        rules = "2019" if params.get("old_dynamics") else "new"
        empty = GameState.empty(0, layout.n_cells)
        episodes.append(Episode(layout, GameState.concat(states) if states else empty, actions, rewards,
                                rules=rules, horizon=int(horizon) if isinstance(horizon, int | float) else None))
    return episodes


def load_overcooked_ai(path: str | Path) -> list[Episode]:
    """Read an overcooked-ai JSON trajectory file (``save_traj_as_json``'s format)."""
    path = Path(path)
    try:
        traj = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise TrajectoryError(f"trajectory file '{path}' does not exist.") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TrajectoryError(f"trajectory file '{path}' is not readable JSON ({exc.__class__.__name__}).") from None
    return from_overcooked_ai(traj)
