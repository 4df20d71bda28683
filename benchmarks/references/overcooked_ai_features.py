"""Run overcooked-ai 1.1.0's own code on states and trajectories that mesh wrote, for comparison.

Run as a script in its own process (never imported into mesh)::

    python overcooked_ai_features.py SRC_DIR --out FILE.json [--states IN.json --arrays OUT.npy]
        [--trajectory TRAJ.json] [--recipes LAYOUT,LAYOUT]

* ``--states``: ``{"layouts": {overcooked-ai layout name: [state dicts]}}``; every state goes
  through ``OvercookedState.from_dict`` and ``featurize_state(state, mlam)`` with the motion
  planner of ``MediumLevelActionManager(mdp, NO_COUNTERS_PARAMS)`` (human_aware_rl's), built in
  memory; the features of both players are written to ``--arrays`` as int16 (N, 2, 96), layouts
  in input order.
* ``--trajectory``: loads an overcooked-ai JSON trajectory file with
  ``AgentEvaluator.load_traj_from_json``, replays every transition with ``get_state_transition``
  of the mdp its ``mdp_params`` describe (comparing next states and sparse rewards) and reports
  each episode's states as ``to_dict`` gives them back.
* ``--recipes``: each named layout's value (``get_recipe_value``, bonus included) and cook time
  of every soup of 1 to 3 onions and tomatoes.

The shims of ``overcooked_ai_runner`` make the package importable (plus stubs for ``tqdm`` and
``gym.Env``, which the trajectory code imports but never uses here).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import types
import warnings

import numpy as np
from overcooked_ai_runner import _shim  # the sibling script (this folder is sys.path[0])

STDOUT = sys.stdout


def _more_shims() -> None:
    gym = sys.modules["gym"]
    if not hasattr(gym, "Env"):
        gym.Env = object
        gym.spaces = types.SimpleNamespace(Discrete=None, Box=None)
    if "tqdm" not in sys.modules:
        tqdm = types.ModuleType("tqdm")
        tqdm.trange = lambda n, **kw: range(n)
        tqdm.tqdm = lambda it=None, **kw: it
        sys.modules["tqdm"] = tqdm


def _in_memory_planners() -> None:
    """Planners are built in memory: ``from_pickle_or_compute`` would write pickles into the package."""
    from overcooked_ai_py.planning.planners import MotionPlanner  # noqa: PLC0415  overcooked-ai: optional reference simulator, importable only in this benchmark subprocess

    MotionPlanner.from_pickle_or_compute = staticmethod(
        lambda mdp, counter_goals, custom_filename=None, force_compute=False, info=False: MotionPlanner(
            mdp, counter_goals=counter_goals))


def featurize_states(layouts: dict) -> tuple[list, dict]:
    from overcooked_ai_py.mdp.overcooked_mdp import OvercookedGridworld, OvercookedState  # noqa: PLC0415  overcooked-ai: optional reference simulator, importable only in this benchmark subprocess
    from overcooked_ai_py.planning.planners import NO_COUNTERS_PARAMS, MotionPlanner  # noqa: PLC0415  overcooked-ai: optional reference simulator, importable only in this benchmark subprocess

    blocks = []
    info = {}
    for name, states in layouts.items():
        mdp = OvercookedGridworld.from_layout_name(name)  # also configures Recipe for this layout
        # featurize_state reads only mlam.motion_planner; the MediumLevelActionManager builds it
        # as MotionPlanner(mdp, counter_goals=NO_COUNTERS_PARAMS["counter_goals"]) (the joint
        # planner it also builds takes minutes and is never used by featurize_state).
        planner = MotionPlanner(mdp, counter_goals=NO_COUNTERS_PARAMS["counter_goals"])
        mlam = types.SimpleNamespace(motion_planner=planner)
        feats = np.zeros((len(states), 2, 96), np.int16)
        parsed = [OvercookedState.from_dict(d) for d in states]
        featurize_s = 0.0
        for k, state in enumerate(parsed):
            t0 = time.perf_counter()
            rows = mdp.featurize_state(state, mlam)
            featurize_s += time.perf_counter() - t0
            for p in range(2):
                row = np.asarray(rows[p], dtype=np.float64)
                if row.shape != (96,) or not np.array_equal(row, np.round(row)):
                    raise SystemExit(f"unexpected featurize_state output {row.shape} on {name}")
                feats[k, p] = row
        blocks.append(feats)
        info[name] = {"states": len(states), "featurize_s": featurize_s,
                      "planner_counter_goals": list(planner.counter_goals)}
    return blocks, info


def check_trajectory(path: str) -> dict:
    from overcooked_ai_py.agents.benchmarking import AgentEvaluator  # noqa: PLC0415  overcooked-ai: optional reference simulator, importable only in this benchmark subprocess
    from overcooked_ai_py.mdp.overcooked_mdp import OvercookedGridworld, OvercookedState  # noqa: PLC0415  overcooked-ai: optional reference simulator, importable only in this benchmark subprocess

    def mdp_of(params: dict):
        params = dict(params)
        name = params.pop("layout_name")
        params.pop("old_dynamics", None)  # 1.1.0 has only the newer rules
        return name, OvercookedGridworld.from_layout_name(name, **params)  # also configures Recipe

    with open(path) as fh:
        first = json.load(fh)["mdp_params"][0]
    mdp_of(first)  # states carry orders (Recipes): Recipe must be configured before loading them
    traj = AgentEvaluator.load_traj_from_json(path)
    episodes = []
    for idx, states in enumerate(traj["ep_states"]):
        name, mdp = mdp_of(traj["mdp_params"][idx])
        actions = traj["ep_actions"][idx]
        rewards = traj["ep_rewards"][idx]
        assert all(type(s) is OvercookedState for s in states) and all(type(a) is tuple for a in actions)
        mismatched_states = mismatched_rewards = 0
        for i in range(len(states) - 1):
            nxt, infos = mdp.get_state_transition(states[i], actions[i])
            mismatched_states += int(nxt != states[i + 1])
            mismatched_rewards += int(sum(infos["sparse_reward_by_agent"]) != rewards[i])
        # chained: from the first state, overcooked-ai's own next states under the file's actions
        state, chained_diverged, chained_return = states[0], 0, 0
        for i, joint in enumerate(actions):
            state, infos = mdp.get_state_transition(state, joint)
            chained_return += sum(infos["sparse_reward_by_agent"])
            if i + 1 < len(states):
                chained_diverged += int(state != states[i + 1])
        episodes.append({"layout_name": name, "length": traj["ep_lengths"][idx], "n_states": len(states),
                         "transitions_checked": len(states) - 1, "mismatched_states": mismatched_states,
                         "mismatched_rewards": mismatched_rewards, "return": traj["ep_returns"][idx],
                         "chained_diverged_states": chained_diverged, "chained_return": chained_return,
                         "states": [s.to_dict() for s in states]})
    return {"episodes": episodes}


def recipe_tables(names: list[str]) -> dict:
    from overcooked_ai_py.mdp.overcooked_mdp import OvercookedGridworld, Recipe  # noqa: PLC0415  overcooked-ai: optional reference simulator, importable only in this benchmark subprocess

    out = {}
    for name in names:
        mdp = OvercookedGridworld.from_layout_name(name)
        state = mdp.get_standard_start_state()
        rows = []
        for a in range(4):
            for b in range(4 - a):
                if a + b == 0:
                    continue
                recipe = Recipe(["onion"] * a + ["tomato"] * b)
                rows.append([a, b, mdp.get_recipe_value(state, recipe), recipe.time])
        out[name] = rows
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("src")
    parser.add_argument("--states", default=None)
    parser.add_argument("--arrays", default=None)
    parser.add_argument("--trajectory", default=None)
    parser.add_argument("--recipes", default=None)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    sys.path.insert(0, args.src)
    sys.stdout = sys.stderr  # anything the package prints stays off the result
    _shim()
    _more_shims()

    warnings.filterwarnings("ignore")
    _in_memory_planners()
    out: dict = {"version": "1.1.0", "python": sys.version.split()[0]}
    if args.states:
        with open(args.states) as fh:
            layouts = json.load(fh)["layouts"]
        blocks, out["featurize"] = featurize_states(layouts)
        np.save(args.arrays, np.concatenate(blocks) if blocks else np.zeros((0, 2, 96), np.int16))
    if args.trajectory:
        out["trajectory"] = check_trajectory(args.trajectory)
    if args.recipes:
        out["recipes"] = recipe_tables(args.recipes.split(","))
    with open(args.out, "w") as fh:
        json.dump(out, fh)


if __name__ == "__main__":
    main()
