"""Check ``featurize(..., spec="overcooked_ai")`` against overcooked-ai 1.1.0's own ``featurize_state``.

``mesh bench overcooked_ai_compat [--states 50000] [--trials] [--json]`` plays games on the five
study layouts under both rule sets (scripted cooks with random moves mixed in, so that pots fill,
cook and get served and objects end up on counters), featurizes every visited state here and in
overcooked-ai 1.1.0 (its sdist from the cache, fetched with pip if absent, run in a subprocess by
``references/overcooked_ai_features.py``) and counts equal rows. ``--trials`` adds every
recorded state of the 2019 human trials (2019 rules). The default encoding is compared too, to
show how often and where it differs (docs/observations.md explains each difference).
``--trajectory FILE`` instead loads an overcooked-ai JSON trajectory file with overcooked-ai's own
code and replays every step there (docs/engine.md). Exit status 1 when a row differs.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from benchmarks.engine import LAYOUTS
from benchmarks.references.runners import overcooked_ai_source, run_runner

if TYPE_CHECKING:
    from mesh.env.layout import Layout
    from mesh.env.state import GameState

OC_NAME = {ours: theirs for ours, theirs, _ in LAYOUTS}
RULES = ("2019", "new")


def play_states(layout: str | Layout, rules: str, n_states: int, seed: int = 0, games: int | None = None) -> GameState:
    """``n_states`` states visited in ``games`` games of scripted play (a batch, one state per row).

    By default ``games`` is ``n_states // 300`` (1 to 16), so that every game lasts long enough
    to cook and serve soups.

    Chef 0 and chef 1 are greedy cooks (:class:`mesh.agents.scripted.GreedyAgent`); in game g a
    random action replaces theirs with probability 0.6 * g / (games - 1), so the batch ranges from
    tidy cooking to near-random play that leaves objects on counters and, under the newer rules,
    starts pots that are not full.
    """
    import numpy as np  # noqa: PLC0415  heavy: `mesh bench overcooked_ai_compat --help` reads only main's signature

    from mesh.agents.scripted import GreedyAgent  # noqa: PLC0415  heavy: as above
    from mesh.env.engine import Engine  # noqa: PLC0415  heavy: as above
    from mesh.env.state import GameState  # noqa: PLC0415  heavy: as above

    eng = Engine(layout, rules=rules)
    lay = eng.layout
    games = max(1, min(games if games is not None else n_states // 300, 16, n_states))
    steps = -(-n_states // games)
    rng = np.random.default_rng(seed)
    cooks = [GreedyAgent(seed=seed + 1 + k, epsilon=0.02) for k in range(2)]
    for k, cook in enumerate(cooks):
        cook.reset(lay, np.full(games, k))
    p_random = np.linspace(0.0, 0.6, games) if games > 1 else np.zeros(1)
    state = eng.reset(games)
    seen = []
    for _ in range(steps):
        seen.append(state.copy())
        joint = np.stack([cooks[0].act(state), cooks[1].act(state)], axis=1)
        noise = rng.random((games, 2)) < p_random[:, None]
        joint = np.where(noise, rng.integers(0, 6, size=(games, 2)), joint)
        eng.step(state, joint)
    return GameState.concat(seen).select(np.arange(n_states))


def trial_states() -> dict[str, GameState]:
    """Every recorded state of the 2019 human trials, per layout (needs the imported trial data)."""
    from mesh.data.trials import load_trials  # noqa: PLC0415  heavy: `mesh bench overcooked_ai_compat --help` reads only main's signature
    from mesh.env.state import GameState  # noqa: PLC0415  heavy: as above

    out: dict[str, list[GameState]] = {}
    for trial in load_trials():
        out.setdefault(trial.layout, []).append(trial.states)
    return {name: GameState.concat(parts) for name, parts in out.items()}


def coverage(lay: Layout, states: GameState) -> dict:
    """How many states show each situation the features must get right."""
    from mesh.env.layout import COUNTER, POT  # noqa: PLC0415  heavy: `mesh bench overcooked_ai_compat --help` reads only main's signature

    counters = lay.terrain == COUNTER
    pots = lay.terrain == POT
    on_counter = states.obj[:, counters]
    pot_soup = states.obj[:, pots] == 4
    tick = states.soup[:, pots, 2]
    items = states.soup[:, pots, 0] + states.soup[:, pots, 1]
    cook = lay.cook_time[states.soup[:, pots, 0], states.soup[:, pots, 1]]
    return {
        "object_on_counter": int((on_counter > 0).any(axis=1).sum()),
        "soup_on_counter": int((on_counter == 4).any(axis=1).sum()),
        "holding_soup": int((states.held == 4).any(axis=1).sum()),
        "pot_idle_partial": int((pot_soup & (tick < 0) & (items < 3)).any(axis=1).sum()),
        "pot_idle_full": int((pot_soup & (tick < 0) & (items == 3)).any(axis=1).sum()),
        "pot_cooking": int((pot_soup & (tick >= 0) & (tick < cook)).any(axis=1).sum()),
        "pot_cooking_not_full": int((pot_soup & (tick >= 0) & (items < 3)).any(axis=1).sum()),
        "pot_ready": int((pot_soup & (tick >= cook)).any(axis=1).sum()),
    }


def _without_cook_times(d: dict) -> dict:
    """The state dict without the soups' ``cook_time``, so that overcooked-ai takes its own recipe times."""
    soups = [o for o in d["objects"] if o["name"] == "soup"]
    soups += [p["held_object"] for p in d["players"] if p["held_object"] and p["held_object"]["name"] == "soup"]
    for soup in soups:
        soup.pop("cook_time", None)
    return d


def overcooked_ai_featurize(batches: list[tuple[str, Layout, GameState]], timeout: float = 1800,
                            fetch: bool = True, with_timing: bool = False):
    """overcooked-ai's ``featurize_state`` of every state: one int16 (N, 2, 96) array per batch.

    Each batch is (overcooked-ai layout name, layout, states). With ``with_timing`` it returns
    ``(arrays, seconds of featurize_state per layout)``. Raises :class:`BenchError` when
    overcooked-ai cannot be fetched or run.
    """
    import numpy as np  # noqa: PLC0415  heavy: `mesh bench overcooked_ai_compat --help` reads only main's signature

    from mesh.env.statedict import state_to_dict  # noqa: PLC0415  heavy: as above

    src = overcooked_ai_source(fetch=fetch)
    with tempfile.TemporaryDirectory(prefix="mesh-compat-") as tmp:
        inp, arrays = Path(tmp) / "states.json", Path(tmp) / "features.npy"
        # The runner takes one list of states per layout name: batches of one layout share it.
        layouts: dict[str, list[dict]] = {}
        for oc_name, lay, states in batches:
            layouts.setdefault(oc_name, []).extend(_without_cook_times(state_to_dict(states, lay, g))
                                                   for g in range(states.n))
        inp.write_text(json.dumps({"layouts": layouts}))
        res = run_runner(sys.executable, "overcooked_ai_features.py",
                          [str(src), "--states", str(inp), "--arrays", str(arrays)], timeout=timeout)
        feats = np.load(arrays)
    timing = {name: v["featurize_s"] for name, v in res["featurize"].items()}
    # Split the runner's output (layouts in first-seen order) back into the batches.
    offsets, start = {}, 0
    for oc_name, rows in layouts.items():
        offsets[oc_name] = start
        start += len(rows)
    out = []
    for oc_name, _, states in batches:
        out.append(feats[offsets[oc_name]: offsets[oc_name] + states.n])
        offsets[oc_name] += states.n
    if with_timing:
        return out, timing
    return out


def overcooked_ai_replay(path: str | Path, fetch: bool = True, timeout: float = 600) -> list[dict]:
    """Load a JSON trajectory file with overcooked-ai 1.1.0's own code and replay every step there.

    One dict per episode: ``layout_name``, ``n_states``, ``transitions_checked``,
    ``mismatched_states`` and ``mismatched_rewards`` (``get_state_transition`` against the file's
    next state and reward; 1.1.0 has only the newer rules), ``return``, ``chained_diverged_states``
    and ``chained_return`` (overcooked-ai's own states from the first one under the file's actions:
    how many differ from the file's, and the reward they earn) and ``states`` (the episode's states
    as overcooked-ai's ``to_dict`` writes them back).
    """
    src = overcooked_ai_source(fetch=fetch)
    res = run_runner(sys.executable, "overcooked_ai_features.py",
                      [str(src), "--trajectory", str(Path(path).resolve())], timeout=timeout)
    return res["trajectory"]["episodes"]


def _states_per_s(lay: Layout, states: GameState, repeats: int = 5, **kw) -> float:
    """The best of ``repeats`` batched ``featurize`` calls into one buffer, in states per second."""
    import numpy as np  # noqa: PLC0415  heavy: `mesh bench overcooked_ai_compat --help` reads only main's signature

    from mesh.env.features import featurize  # noqa: PLC0415  heavy: as above

    buf = np.empty((states.n, 2, 96), np.float32)
    featurize(lay, states, out=buf, **kw)  # compile or load the kernel
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        featurize(lay, states, out=buf, **kw)
        best = min(best, time.perf_counter() - t0)
    return states.n / best


def compare(n_states: int = 50_000, layouts: tuple[str, ...] | None = None, rules: tuple[str, ...] = RULES,
            seed: int = 0, trials: bool = False, fetch: bool = True) -> dict:
    """Play, featurize both ways and count equal rows per (layout, rules); see the module docstring.

    ``layouts``: the five study layouts by default.
    """
    import numpy as np  # noqa: PLC0415  heavy: `mesh bench overcooked_ai_compat --help` reads only main's signature

    from mesh.env.features import featurize  # noqa: PLC0415  heavy: as above
    from mesh.env.layout import STUDY_LAYOUTS, load_layout  # noqa: PLC0415  heavy: as above
    from mesh.env.statedict import state_to_dict  # noqa: PLC0415  heavy: as above

    layouts = STUDY_LAYOUTS if layouts is None else layouts
    t0 = time.perf_counter()
    cases = [(name, r) for name in layouts for r in rules]
    per_case = -(-n_states // len(cases))
    batches = []
    for k, (name, r) in enumerate(cases):
        lay = load_layout(name)
        batches.append((f"{name}/{r}/play", OC_NAME.get(name, name), lay, r,
                        play_states(lay, r, per_case, seed=seed + 100 * k)))
    if trials:
        for name, states in trial_states().items():
            batches.append((f"{name}/2019/trials", OC_NAME.get(name, name), load_layout(name), "2019", states))
    t_play = time.perf_counter() - t0
    theirs, their_s = overcooked_ai_featurize([(oc, lay, s) for _, oc, lay, _, s in batches], fetch=fetch,
                                              with_timing=True)
    t_ref = time.perf_counter() - t0 - t_play
    report: dict = {"overcooked_ai": "1.1.0", "cases": {}}
    total = equal = default_equal = 0
    for (label, _, lay, r, states), ref in zip(batches, theirs, strict=True):
        ours = featurize(lay, states, rules=r, spec="overcooked_ai")
        default = featurize(lay, states, rules=r)
        rows_equal = np.all(ours == ref, axis=2)
        default_rows = np.all(default == ref, axis=2)
        differing = np.flatnonzero(np.any(default != ref, axis=(0, 1)))
        report["cases"][label] = {
            "states": int(states.n), "rows": int(rows_equal.size), "rows_equal": int(rows_equal.sum()),
            "default_rows_equal": int(default_rows.sum()),
            "default_differs_at": [int(i) for i in differing],
            "coverage": coverage(lay, states),
        }
        if not rows_equal.all():
            g, p = np.argwhere(~rows_equal)[0]
            report["cases"][label]["first_mismatch"] = {
                "state": state_to_dict(states, lay, int(g)), "player": int(p),
                "indices": [int(i) for i in np.flatnonzero(ours[g, p] != ref[g, p])]}
        total += rows_equal.size
        equal += int(rows_equal.sum())
        default_equal += int(default_rows.sum())
    # Throughput, side by side in this run: states per second (both players' 96 features).
    speed = {}
    for label, _, lay, r, states in batches:
        if label.endswith("/play") and lay.name not in speed:
            speed[lay.name] = {
                "mesh_overcooked_ai": _states_per_s(lay, states, spec="overcooked_ai"),
                "mesh_default": _states_per_s(lay, states, rules=r)}
    n_by_oc: dict[str, int] = {}
    for _, oc, _, _, states in batches:
        n_by_oc[oc] = n_by_oc.get(oc, 0) + states.n
    for name in speed:
        oc = OC_NAME.get(name, name)
        speed[name]["overcooked_ai_featurize_state"] = n_by_oc[oc] / their_s[oc]
    report["states_per_s"] = speed
    report.update({"states": total // 2, "rows": total, "rows_equal": equal, "all_equal": equal == total,
                   "default_rows_equal": default_equal,
                   "seconds": {"play": round(t_play, 1), "overcooked_ai": round(t_ref, 1),
                               "total": round(time.perf_counter() - t0, 1)}})
    return report


def _print_table(rep: dict) -> None:
    print(f"{'case':<38}{'states':>8}{'equal rows':>12}{'default equal':>15}  default differs at")
    for label, c in rep["cases"].items():
        print(f"{label:<38}{c['states']:>8}{c['rows_equal']:>8}/{c['rows']:<6}{c['default_rows_equal']:>8}"
              f"       {','.join(map(str, c['default_differs_at'])) or '-'}")
    print(f"total: {rep['rows_equal']}/{rep['rows']} rows equal on {rep['states']} states "
          f"({'all equal' if rep['all_equal'] else 'MISMATCH'}); default spec equal on {rep['default_rows_equal']}; "
          f"{rep['seconds']['total']} s (overcooked-ai {rep['seconds']['overcooked_ai']} s)")
    print("states per second (one state = both players' 96 features; mesh: one batched call per layout):")
    for name, v in rep["states_per_s"].items():
        print(f"  {name:<24} overcooked-ai featurize_state {v['overcooked_ai_featurize_state']:>9,.0f}   "
              f"mesh spec=overcooked_ai {v['mesh_overcooked_ai']:>12,.0f}   mesh default {v['mesh_default']:>12,.0f}")


def _print_replay(episodes: list[dict], as_json: bool) -> int:
    for ep in episodes:
        ep.pop("states")
    if as_json:
        print(json.dumps(episodes))
        return 0
    for k, ep in enumerate(episodes):
        print(f"episode {k}: {ep['layout_name']}, {ep['n_states']} states, {ep['transitions_checked']} transitions "
              f"replayed by overcooked-ai: {ep['mismatched_states']} next states and {ep['mismatched_rewards']} "
              f"rewards differ; return {ep['return']}; chained from the first state: "
              f"{ep['chained_diverged_states']} of {ep['transitions_checked']} states diverge, "
              f"return {ep['chained_return']}")
    return 0


def main(
    states: int = typer.Option(50_000, min=1, help="States from play, over all layouts and rules."),
    seed: int = typer.Option(0, help="Seed of the scripted play."),
    trials: bool = typer.Option(False, "--trials", help="Also every recorded state of the 2019 trials."),
    as_json: bool = typer.Option(False, "--json", help="Print the whole report as JSON."),
    trajectory: Path | None = typer.Option(None, exists=True, dir_okay=False, metavar="FILE",
                                           help="Instead: load this JSON trajectory file in overcooked-ai and replay it there."),
) -> None:
    """Check featurize(spec="overcooked_ai") against overcooked-ai's featurize_state (exit 1 on a mismatch)."""
    if trajectory is not None:
        _print_replay(overcooked_ai_replay(trajectory), as_json)
        return
    rep = compare(states, seed=seed, trials=trials)
    if as_json:
        print(json.dumps(rep))
    else:
        _print_table(rep)
    if not rep["all_equal"]:
        raise typer.Exit(1)
