"""overcooked-ai compatibility: ``featurize(spec="overcooked_ai")``, JSON trajectories, bonus orders.

The comparisons run overcooked-ai 1.1.0's own code (its sdist from the cache, fetched with pip if
absent) in a subprocess, as the engine benchmark does; they are skipped only when the sdist
cannot be fetched. ``mesh bench overcooked_ai_compat`` runs the same comparison on 50,000 states;
``benchmarks/overcooked_ai_compat.py`` is loaded by its path.
"""

from __future__ import annotations

import importlib
import json
import sys

import numpy as np
import pytest

from mesh.agents.scripted import GreedyAgent
from mesh.cli.bench import load_benchmark
from mesh.env import Engine, GameState, featurize, load_layout, state_from_dict, state_to_dict
from mesh.env.layout import parse_layout
from mesh.env.state import SOUP
from mesh.env.trajectories import (
    Episode,
    RulesWarning,
    TrajectoryError,
    from_overcooked_ai,
    load_overcooked_ai,
    play_episode,
    save_overcooked_ai,
    to_overcooked_ai,
)
from mesh.errors import LayoutError, StateError

compat = load_benchmark("overcooked_ai_compat")
runners = importlib.import_module("benchmarks.references.runners")
RULES, compare, play_states = compat.RULES, compat.compare, compat.play_states
overcooked_ai_featurize, overcooked_ai_replay = compat.overcooked_ai_featurize, compat.overcooked_ai_replay

TOMATO_KITCHEN = """{
    "grid": \"\"\"XXXPXTX
                 O 1   S
                 X  2 XX
                 XDXPXXX\"\"\",
    "start_all_orders": [{"ingredients": ["onion", "onion", "onion"]}, {"ingredients": ["tomato", "onion"]}],
    "start_bonus_orders": [{"ingredients": ["onion", "tomato"]}],
    "recipe_values": [20, 9],
}"""


@pytest.fixture(scope="module")
def oc_src():
    try:
        return runners.overcooked_ai_source(fetch=True)
    except (runners.BenchError, OSError) as exc:
        pytest.skip(f"the overcooked-ai 1.1.0 sdist cannot be fetched ({exc})")


def _runner(src, *args, timeout=600) -> dict:
    return runners.run_runner(sys.executable, "overcooked_ai_features.py", [str(src), *args], timeout=timeout)


# ---- featurize(spec="overcooked_ai") against overcooked-ai's featurize_state ----------------------------

def test_featurize_equals_featurize_state_on_the_five_layouts_both_rules(oc_src):
    rep = compare(n_states=8000, seed=7)
    assert len(rep["cases"]) == 10
    for label, case in rep["cases"].items():
        assert case["rows_equal"] == case["rows"] == 1600, (label, case.get("first_mismatch"))
        cov = case["coverage"]
        # the sample must hold the situations where the two encodings part ways
        assert cov["object_on_counter"] > 0 and cov["pot_ready"] > 0 and cov["holding_soup"] > 0, label
        assert case["default_rows_equal"] < case["rows"], label
    news = [c["coverage"] for label, c in rep["cases"].items() if "/new/" in label]
    assert sum(c["pot_cooking_not_full"] for c in news) > 0
    assert rep["all_equal"] and rep["states"] == 8000


def test_featurize_equals_featurize_state_with_tomatoes(oc_src):
    """overcooked-ai's own tomato kitchen (its file from the sdist), random-ish play, newer rules."""
    text = (oc_src / "overcooked_ai_py" / "data" / "layouts" / "cramped_room_tomato.layout").read_text()
    lay = parse_layout(text, name="cramped_room_tomato")
    states = _scramble(lay, play_states(lay, "new", 1500, seed=3), np.random.default_rng(3))
    assert (states.held == 2).any() and (states.soup[..., 1] > 0).any()  # tomatoes held and in soups
    (theirs,) = overcooked_ai_featurize([("cramped_room_tomato", lay, states)])
    ours = featurize(lay, states, rules="new", spec="overcooked_ai")
    assert np.array_equal(ours, theirs)


def _scramble(lay, states: GameState, rng) -> GameState:
    """Random pot contents (any mix, idle, cooking or ready), counter objects and held objects."""
    from mesh.env.layout import COUNTER, POT

    s = states.copy()
    n = s.n
    for c in np.flatnonzero(lay.terrain == POT):
        items = rng.integers(0, 4, n)
        n_on = rng.integers(0, items + 1)
        cook = lay.cook_time[n_on, items - n_on]
        tick = np.where(rng.random(n) < 0.4, -1, (rng.random(n) * (cook + 1)).astype(int))
        s.obj[:, c] = np.where(items > 0, SOUP, 0)
        s.soup[:, c] = np.stack([n_on, items - n_on, np.where(items > 0, tick, 0)], axis=1)
    counters = np.flatnonzero(lay.terrain == COUNTER)
    s.obj[:, counters] = rng.choice(5, size=(n, counters.size), p=[0.7, 0.1, 0.1, 0.05, 0.05])
    for c in counters:
        soups = s.obj[:, c] == SOUP
        s.soup[soups, c] = [1, 2, 20]
    s.held[:] = rng.integers(0, 5, size=(n, 2))
    s.held_soup[:] = np.where((s.held == SOUP)[..., None], [2, 1, 20], 0)
    return s


def test_featurize_equals_featurize_state_on_scrambled_states(oc_src):
    """Play states of the five layouts with random pots (any mix and tick), counters and hands."""
    OC_NAME = compat.OC_NAME

    rng = np.random.default_rng(11)
    batches = []
    for name in OC_NAME:
        lay = load_layout(name)
        batches.append((OC_NAME[name], lay, _scramble(lay, play_states(lay, "new", 600, seed=5), rng)))
    for (_, lay, states), theirs in zip(batches, overcooked_ai_featurize(batches), strict=True):
        assert np.array_equal(featurize(lay, states, rules="new", spec="overcooked_ai"), theirs), lay.name


def test_recipe_values_and_times_match_overcooked_ai(oc_src):
    names = ["bonus_order_test", "cramped_room_tomato", "tutorial_2", "long_cook_time", "cramped_room"]
    res = _runner(oc_src, "--recipes", ",".join(names))["recipes"]
    folder = oc_src / "overcooked_ai_py" / "data" / "layouts"
    for name in names:
        lay = parse_layout((folder / f"{name}.layout").read_text(), name=name)
        for a, b, value, time in res[name]:
            assert (lay.soup_value[a, b], lay.cook_time[a, b]) == (value, time), (name, a, b)
    assert load_layout(str(folder / "bonus_order_test.layout")).bonus_orders == ((1, 1), (0, 3))


# ---- the overcooked_ai spec on hand-made states -----------------------------------------------------------

def _state(layout, players, objects=(), held=(None, None)) -> GameState:
    d = {"players": [{"position": list(p), "orientation": list(o), "held_object": h}
                     for (p, o), h in zip(players, held, strict=True)],
         "objects": list(objects), "bonus_orders": [], "timestep": 0}
    return state_from_dict(d, layout)


def _soup(xy, onions, tick):
    return {"name": "soup", "position": list(xy), "_ingredients": [{"name": "onion", "position": list(xy)}] * onions,
            "cooking_tick": tick}


def test_spec_counters_are_never_targets_and_unreachable_pots_are_absent():
    lay = load_layout("forced_coordination")
    # chef 0 at (3, 1) on the right-hand side; an onion and a soup on counters, both reachable
    s = _state(lay, [((3, 1), (0, -1)), ((1, 2), (0, 1))],
               objects=[{"name": "onion", "position": [2, 1]}, _soup((2, 2), 3, 20)])
    oc = featurize(lay, s, spec="overcooked_ai")[0, 0]
    default = featurize(lay, s)[0, 0]
    assert list(oc[8:10]) == [0, 0] and list(default[8:10]) == [-1, 0]  # the onion on the counter
    assert list(oc[14:18]) == [0, 0, 0, 0] and list(default[14:18]) == [-1, 1, 3, 0]  # the counter soup
    assert list(oc[20:22]) == [0, 0] and list(default[20:22]) != [0, 0]  # empty counters
    # the right-hand side reaches both pots, the left-hand chef none: its pot blocks are zeros
    assert oc[22] == 1 and oc[32] == 1
    partner = featurize(lay, s, spec="overcooked_ai")[0, 1]
    assert not partner[22:42].any() and default[46 + 22] == 1


def test_spec_pot_flags_follow_overcooked_ai_soups():
    lay = load_layout("cramped_room")
    players = [((1, 1), (0, -1)), ((3, 1), (0, -1))]
    one_onion_cooking = _state(lay, players, objects=[_soup((2, 0), 1, 5)])
    f = featurize(lay, one_onion_cooking, rules="new", spec="overcooked_ai")[0, 0]
    exists, empty, full, cooking, ready, n_on, n_tom, left = f[22:30]
    assert (exists, empty, full, cooking, ready, n_on, n_tom, left) == (1, 0, 1, 1, 0, 1, 0, 15)
    assert featurize(lay, one_onion_cooking, rules="new")[0, 0, 24] == 0  # default: full means 3 items
    past_cook_time = _state(lay, players, objects=[_soup((2, 0), 3, 59)])  # the 2019 tick runs on
    f = featurize(lay, past_cook_time, rules="2019", spec="overcooked_ai")[0, 0]
    assert list(f[22:30]) == [1, 0, 1, 0, 1, 3, 0, 0]
    held = {"name": "soup", "position": [1, 1], "_ingredients": [{"name": "onion", "position": [1, 1]}] * 2,
            "cooking_tick": 20}
    f = featurize(lay, _state(lay, players, held=(held, None)), spec="overcooked_ai")[0]
    assert f[0, 5] == 1 and list(f[0, 14:18]) == [0, 0, 2, 0] and list(f[1, 46 + 14:46 + 18]) == [0, 0, 2, 0]


def test_unknown_spec_is_refused():
    lay = load_layout("cramped_room")
    with pytest.raises(ValueError, match="unknown feature spec"):
        featurize(lay, Engine(lay).reset(1), spec="carroll")


def test_spec_rows_are_fully_written_into_a_reused_buffer():
    lay = load_layout("coordination_ring")
    states = play_states(lay, "new", 300, seed=1)
    buf = np.full((300, 2, 96), np.nan, np.float32)
    featurize(lay, states, out=buf, spec="overcooked_ai")
    assert np.array_equal(buf, featurize(lay, states, spec="overcooked_ai"))


# ---- trajectories -------------------------------------------------------------------------------------

def _greedy_pair(seed, epsilon=0.2):
    return [GreedyAgent(seed=seed, epsilon=epsilon), GreedyAgent(seed=seed + 1, epsilon=epsilon)]


def test_exported_trajectory_loads_and_replays_in_overcooked_ai(oc_src, tmp_path):
    episodes = [play_episode("counter_circuit", _greedy_pair(1), 400), play_episode("cramped_room", _greedy_pair(3), 250)]
    assert all(ep.rewards.sum() > 0 for ep in episodes)  # soups were served, so replay checks rewards too
    path = save_overcooked_ai(tmp_path / "traj.json", episodes)
    res = overcooked_ai_replay(path)
    written = json.loads(path.read_text())
    for k, (ep, got) in enumerate(zip(episodes, res, strict=True)):
        assert got["n_states"] == ep.length and got["transitions_checked"] == ep.length - 1
        assert got["mismatched_states"] == 0 and got["mismatched_rewards"] == 0
        assert got["return"] == ep.rewards.sum()
        assert got["chained_diverged_states"] == 0 and got["chained_return"] == ep.rewards.sum()
        assert got["states"] == written["ep_states"][k]  # overcooked-ai writes back what it read
    assert res[0]["layout_name"] == "counter_circuit_o_1order"


def test_2019_rules_export_warns_and_the_chained_replay_shows_the_divergence(oc_src, tmp_path):
    ep = play_episode("cramped_room", _greedy_pair(1), 400, rules="2019")
    with pytest.warns(RulesWarning, match="ignores their 'old_dynamics' flag"):
        path = save_overcooked_ai(tmp_path / "old.json", [ep])
    got = overcooked_ai_replay(path)[0]
    assert got["chained_diverged_states"] > 0  # overcooked-ai's own game drifts away from the recorded one
    assert got["mismatched_states"] > 0 and got["chained_return"] != ep.rewards.sum()


def test_trajectory_round_trip_is_exact(tmp_path):
    custom = parse_layout(TOMATO_KITCHEN, name="tomato_kitchen")
    episodes = [play_episode("forced_coordination", _greedy_pair(5), 120, rules="2019"),
                play_episode(custom, _greedy_pair(7, epsilon=0.6), 200, rules="new")]
    with pytest.warns(RulesWarning, match="1 of the exported episodes follow the 2019 rules"):
        back = load_overcooked_ai(save_overcooked_ai(tmp_path / "t.json", episodes))
    for a, b in zip(episodes, back, strict=True):
        assert a.states.equals(b.states) and np.array_equal(a.actions, b.actions)
        assert np.array_equal(a.rewards, b.rewards) and (a.rules, a.horizon) == (b.rules, b.horizon)
        assert a.layout.grid == b.layout.grid and np.array_equal(a.layout.soup_value, b.layout.soup_value)
    assert back[0].layout is load_layout("forced_coordination")
    assert back[1].layout.bonus_orders == ((1, 1),) and back[1].layout.soup_value[1, 1] == 18


def test_trial_export(tmp_path):
    lay = load_layout("cramped_room")
    states = play_states(lay, "2019", 50, games=1)
    from types import SimpleNamespace

    trial = SimpleNamespace(layout_obj=lay, states=GameState.concat([states, states.select(49)]),
                            actions=np.zeros((50, 2), np.int8), recorded_reward=np.zeros(50, np.float32), n_steps=50)
    from mesh.env.trajectories import episode_from_trial

    ep = episode_from_trial(trial)
    with pytest.warns(RulesWarning):
        d = to_overcooked_ai([ep])
    assert d["mdp_params"][0]["old_dynamics"] is True and len(d["ep_states"][0]) == 50
    assert from_overcooked_ai(json.loads(json.dumps(d)))[0].states.equals(states)


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.pop("ep_states"), "'ep_states' list"),
    (lambda d: d["ep_actions"][0].__setitem__(3, ["up", "down"]), "unknown action"),
    (lambda d: d["ep_actions"][0].pop(), "states and"),
    (lambda d: d["mdp_params"][0].update(layout_name="nowhere", terrain=None), "not shipped here"),
    (lambda d: d["ep_states"][0][0].update(bonus_orders=[{"ingredients": ["onion"]}]), "bonus orders"),
])
def test_malformed_trajectories_are_refused_in_one_sentence(mutate, message):
    d = to_overcooked_ai([play_episode("cramped_room", _greedy_pair(2), 10)])
    mutate(d)
    with pytest.raises((TrajectoryError, StateError), match=message) as err:
        from_overcooked_ai(d)
    assert str(err.value).count(". ") == 0 and str(err.value).endswith(".")


def test_episode_lengths_must_agree():
    lay = load_layout("cramped_room")
    with pytest.raises(TrajectoryError, match="as many states"):
        Episode(lay, Engine(lay).reset(2), np.zeros((3, 2)), np.zeros(3))


def test_missing_trajectory_file(tmp_path):
    with pytest.raises(TrajectoryError, match="does not exist"):
        load_overcooked_ai(tmp_path / "none.json")


# ---- bonus orders ----------------------------------------------------------------------------------

def test_bonus_orders_pay_twice_and_travel_in_state_dicts():
    lay = parse_layout(TOMATO_KITCHEN, name="tomato_kitchen")
    assert lay.bonus_orders == ((1, 1),) and lay.soup_value[1, 1] == 18 and lay.soup_value[3, 0] == 20
    eng = Engine(lay, rules="new")
    s = eng.reset(1)
    # chef 0 holds a ready onion-tomato soup, one step from facing the serving window at (6, 1)
    s.pos[0, 0], s.ori[0, 0] = lay.cell(5, 1), 2
    s.held[0, 0], s.held_soup[0, 0] = SOUP, (1, 1, 20)
    res = eng.step(s, np.array([[5, 4]]))
    assert res.reward[0] == 18
    d = state_to_dict(s, lay)
    assert d["bonus_orders"] == [{"ingredients": ["onion", "tomato"]}]
    assert state_from_dict(d, lay).equals(s)
    d["bonus_orders"] = []
    with pytest.raises(StateError, match="bonus orders"):
        state_from_dict(d, lay)
    d = state_to_dict(s, lay)
    d["all_orders"] = [{"ingredients": ["tomato", "tomato"]}]
    with pytest.raises(StateError, match="the state's orders"):
        state_from_dict(d, lay)


def test_bonus_orders_must_be_orders():
    text = TOMATO_KITCHEN.replace('"start_bonus_orders": [{"ingredients": ["onion", "tomato"]}]',
                                  '"start_bonus_orders": [{"ingredients": ["tomato"]}]')
    with pytest.raises(LayoutError, match="bonus orders must be distinct and each one of the layout's orders"):
        parse_layout(text, name="bad")


@pytest.mark.parametrize("rules", RULES)
def test_play_states_sample_size(rules):
    assert play_states("cramped_room", rules, 37, games=5).n == 37


def test_wrappers_serve_the_overcooked_ai_features():
    from mesh.env.pettingzoo_env import OvercookedParallelEnv

    env = OvercookedParallelEnv("forced_coordination", rules="new", obs="features_overcooked_ai")
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(60):
        expected = featurize(env.game.layout, env.game.state, spec="overcooked_ai")[0]
        for i, agent in enumerate(("player_0", "player_1")):
            assert np.array_equal(obs[agent], expected[i]) and env.observation_space(agent).contains(obs[agent])
        obs, *_ = env.step({a: int(rng.integers(6)) for a in ("player_0", "player_1")})
    with pytest.raises(ValueError, match="features_overcooked_ai"):
        OvercookedParallelEnv("cramped_room", obs="carroll")
