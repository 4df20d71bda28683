"""Time overcooked-ai 1.1.0's single-game step and ``featurize_state`` on random joint actions.

Run as a script in its own process (never imported into mesh): ``python overcooked_ai_runner.py
SRC_DIR --layouts a,b --seconds S --out FILE``. ``SRC_DIR`` is the extracted sdist's ``src``
folder. The script shims what that NumPy-1 era code needs (``np.Inf``, ``np.int``...; a stub
``gym`` for the package's ``__init__``), builds each layout's motion planner in memory (nothing is
written to disk), times blocks of steps (``peak``: the best block; ``mean``: the whole run) and
writes one JSON object.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
import types
import warnings

import numpy as np

STDOUT = sys.stdout
BLOCK = 20  # steps per timed block


def _shim() -> None:
    """Make overcooked-ai 1.1.0 importable under NumPy 2 without gym installed."""
    for name, value in (("Inf", np.inf), ("NaN", np.nan), ("int", int), ("float", float), ("bool", bool),
                        ("object", object), ("product", np.prod)):
        if name not in np.__dict__:
            setattr(np, name, value)
    if "gym" not in sys.modules:
        gym = types.ModuleType("gym")
        envs = types.ModuleType("gym.envs")
        registration = types.ModuleType("gym.envs.registration")
        registration.register = lambda *args, **kwargs: None
        gym.envs = envs
        envs.registration = registration
        sys.modules.update({"gym": gym, "gym.envs": envs, "gym.envs.registration": registration})


def bench_layout(name: str, seconds: float, horizon: int, seed: int) -> dict:
    """Steps per second of get_state_transition + featurize_state (both players), one game."""
    from overcooked_ai_py.mdp.actions import Action  # noqa: PLC0415  overcooked-ai: optional reference simulator, importable only in this benchmark subprocess
    from overcooked_ai_py.mdp.overcooked_mdp import OvercookedGridworld  # noqa: PLC0415  overcooked-ai: optional reference simulator, importable only in this benchmark subprocess
    from overcooked_ai_py.planning.planners import NO_COUNTERS_PARAMS, MotionPlanner  # noqa: PLC0415  overcooked-ai: optional reference simulator, importable only in this benchmark subprocess

    mdp = OvercookedGridworld.from_layout_name(name)
    t0 = time.perf_counter()
    # featurize_state reads only ``mlam.motion_planner``: build that planner exactly as the
    # MediumLevelActionManager would (its default NO_COUNTERS_PARAMS), in memory. Going through
    # from_pickle_or_compute would write a pickle into the package; the joint planner it also
    # builds takes minutes per layout and featurize_state never uses it.
    planner = MotionPlanner(mdp, counter_goals=NO_COUNTERS_PARAMS["counter_goals"])
    mlam = types.SimpleNamespace(motion_planner=planner)
    setup_s = time.perf_counter() - t0
    rng = random.Random(seed)
    actions = Action.ALL_ACTIONS
    joint = [(rng.choice(actions), rng.choice(actions)) for _ in range(100_000)]
    state = mdp.get_standard_start_state()
    mdp.featurize_state(state, mlam)  # warm up
    t_step = t_feat = 0.0
    n = 0
    best = float("inf")  # fastest block of BLOCK steps, step + featurize
    t_start = time.perf_counter()
    while time.perf_counter() - t_start < seconds or n == 0:
        block = 0.0
        for _ in range(BLOCK):
            if n % horizon == 0:
                state = mdp.get_standard_start_state()
            a = time.perf_counter()
            state, _ = mdp.get_state_transition(state, joint[n % len(joint)])
            b = time.perf_counter()
            mdp.featurize_state(state, mlam)
            c = time.perf_counter()
            t_step += b - a
            t_feat += c - b
            block += c - a
            n += 1
        best = min(best, block)
    return {"steps": n, "planner_setup_s": setup_s, "step_s": t_step, "featurize_s": t_feat,
            "step_per_s": n / t_step, "step_featurize_per_s": n / (t_step + t_feat),
            "peak": BLOCK / best, "mean": n / (t_step + t_feat)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("src")
    parser.add_argument("--layouts", required=True)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--horizon", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the JSON here instead of stdout")
    args = parser.parse_args()
    sys.path.insert(0, args.src)
    sys.stdout = sys.stderr  # anything the package prints stays off the JSON channel
    _shim()

    warnings.filterwarnings("ignore")
    out = {"version": "1.1.0", "python": sys.version.split()[0], "layouts": {}}
    for name in args.layouts.split(","):
        out["layouts"][name] = bench_layout(name, args.seconds, args.horizon, args.seed)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(out, fh)
    else:
        json.dump(out, STDOUT)


if __name__ == "__main__":
    main()
