"""The PettingZoo and Gymnasium wrappers: API checkers, horizon, shaping, infos, seeding, rendering."""

from __future__ import annotations

import subprocess
import sys
import types
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.test.seed_test import parallel_seed_test
from PIL import Image

from mesh.env import Engine, featurize, load_layout, lossless, pettingzoo_env, state_to_dict
from mesh.env.agent import Agent, RandomAgent, StayAgent
from mesh.env.events import (
    EV_PICKUP_DISH_DISPENSER,
    EV_PICKUP_SOUP_POT,
    EV_POT_ONION,
    EV_POT_TOMATO,
    EV_SERVE_SOUP,
    F_USEFUL_DISH,
    Events,
)
from mesh.env.gym_env import ENV_ID, OvercookedSingleAgentEnv, encode, env_ids, observation_space
from mesh.env.layout import STUDY_LAYOUTS
from mesh.env.pettingzoo_env import OvercookedParallelEnv
from mesh.env.rewards import Shaping, player_rewards, shaping_rewards
from mesh.errors import ActionError, MeshError

UP, DOWN, RIGHT, LEFT, STAY, INTERACT = range(6)


# ---- API checkers ---------------------------------------------------------------------------------

@pytest.mark.parametrize("obs", ["features", "lossless"])
def test_parallel_api(obs: str):
    parallel_api_test(OvercookedParallelEnv("coordination_ring", obs=obs, horizon=60), num_cycles=200)
    parallel_seed_test(lambda: OvercookedParallelEnv("counter_circuit", obs=obs, horizon=30, shaping_factor=1.0))


@pytest.mark.parametrize(("obs", "partner", "index"), [("features", None, 0), ("features", "random", "random"),
                                                       ("lossless", "random", 1)])
def test_gym_check_env(obs: str, partner, index):
    env = OvercookedSingleAgentEnv("asymmetric_advantages", obs=obs, partner=partner, learner_index=index,
                                   shaping_factor=1.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert not [w for w in caught if "render" not in str(w.message)], [str(w.message) for w in caught]


def test_registered_ids():
    assert env_ids() == [ENV_ID] + [f"mesh/Overcooked-{n}-v0" for n in STUDY_LAYOUTS]
    for env_id in env_ids():
        env = gym.make(env_id)
        obs, info = env.reset(seed=0)
        assert obs.shape == (96,) and env.observation_space.contains(obs)
        env.close()
    env = gym.make(ENV_ID, layout="forced_coordination", obs="lossless")
    assert env.unwrapped.layout.name == "forced_coordination"
    assert env.reset(seed=0)[0].shape == (5, 5, 26)


def test_registration_imports_nothing_heavy():
    code = ("import sys, gymnasium as gym; gym.make('mesh.env.gym_env:mesh/Overcooked-v0'); "
            "heavy = [m for m in ('torch', 'stable_baselines3', 'pandas', 'matplotlib') if m in sys.modules]; "
            "assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


# ---- observations ---------------------------------------------------------------------------------

@pytest.mark.parametrize("rules", ["2019", "new"])
def test_observations_stay_in_their_spaces(rules: str):
    rng = np.random.default_rng(0)
    for name in STUDY_LAYOUTS:
        layout = load_layout(name)
        spaces = {k: observation_space(layout, k) for k in ("features", "lossless")}
        eng = Engine(layout, rules=rules)
        s = eng.reset(32)
        for t in range(300):
            acts = rng.integers(0, 6, (32, 2))
            acts[rng.random((32, 2)) < 0.3] = INTERACT
            eng.step(s, acts)
            if t % 25 == 0:
                for kind, space in spaces.items():
                    obs = encode(layout, s, kind, 400, rules)
                    assert obs.dtype == np.float32 and obs.shape[2:] == space.shape
                    low = np.broadcast_to(space.low, obs.shape)
                    high = np.broadcast_to(space.high, obs.shape)
                    assert ((obs >= low) & (obs <= high)).all(), (name, kind)


def test_observations_are_the_encodings():
    layout = load_layout("counter_circuit")
    env = OvercookedParallelEnv(layout, obs="lossless", horizon=100)
    env.reset()
    obs, *_ = env.step({"player_0": UP, "player_1": LEFT})
    grids = lossless(layout, env.state_now, horizon=100)[0]
    assert np.array_equal(obs["player_0"], grids[0]) and np.array_equal(obs["player_1"], grids[1])
    genv = OvercookedSingleAgentEnv(layout, learner_index=1, partner="stay")
    o, _ = genv.reset(seed=1)
    assert np.array_equal(o, featurize(layout, Engine(layout).reset(1))[0, 1])
    o, *_ = genv.step(RIGHT)
    assert np.array_equal(o, featurize(layout, genv.game.state)[0, 1])


def test_reset_from_a_state():
    layout = load_layout("cramped_room")
    eng = Engine(layout)
    s = eng.reset(1)
    eng.step(s, np.array([[UP, DOWN]]))
    s.t[0] = 7
    env = OvercookedParallelEnv(layout, horizon=10)
    for start in (s, state_to_dict(s, layout)):
        obs, infos = env.reset(options={"state": start})
        assert np.array_equal(obs["player_1"], featurize(layout, s)[0, 1]) and infos["player_0"]["timestep"] == 7
        for _ in range(3):
            _, _, _, trunc, _ = env.step({"player_0": STAY, "player_1": STAY})
        assert trunc["player_0"] and not env.agents  # 7 + 3 = horizon


# ---- horizon --------------------------------------------------------------------------------------

def test_parallel_truncates_at_horizon():
    env = OvercookedParallelEnv("cramped_room", horizon=5)
    env.reset(seed=0)
    for t in range(1, 6):
        assert env.agents == ["player_0", "player_1"]
        _, _, term, trunc, infos = env.step({"player_0": RIGHT, "player_1": LEFT})
        assert not any(term.values()) and all(v == (t == 5) for v in trunc.values())
        assert infos["player_1"]["timestep"] == t
    assert env.agents == []
    with pytest.raises(ActionError, match="reset"):
        env.step({"player_0": STAY, "player_1": STAY})
    env.reset()
    assert env.agents == ["player_0", "player_1"]


def test_default_horizon_is_400():
    env = OvercookedSingleAgentEnv("cramped_room")
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, _ = env.step(STAY)
        steps += 1
        assert not term
        if trunc:
            break
    assert steps == 400
    with pytest.raises(MeshError, match="reset"):
        env.step(STAY)


# ---- shaping --------------------------------------------------------------------------------------

# Chef 0 in cramped_room cooks and serves one onion soup while chef 1 stays: (action, expected event).
SCRIPT = (
    [(UP, "none"), (LEFT, "none"), (INTERACT, "pickup_onion_dispenser"),
     (RIGHT, "none"), (UP, "none"), (INTERACT, "pot_onion")]
    + [(LEFT, "none"), (INTERACT, "pickup_onion_dispenser"), (RIGHT, "none"), (UP, "none"),
       (INTERACT, "pot_onion")] * 2
    + [(LEFT, "none"), (DOWN, "none"), (INTERACT, "pickup_dish_dispenser")] + [(STAY, "none")] * 15
    + [(UP, "none"), (RIGHT, "none"), (UP, "none"), (INTERACT, "pickup_soup_pot"),
       (DOWN, "none"), (RIGHT, "none"), (DOWN, "none"), (INTERACT, "serve_soup")]
)
SHAPED = {"pot_onion": 3.0, "pickup_dish_dispenser": 3.0, "pickup_soup_pot": 5.0}


def _play_script(**kwargs) -> tuple[np.ndarray, list]:
    env = OvercookedParallelEnv("cramped_room", horizon=len(SCRIPT), **kwargs)
    env.reset()
    rewards, infos = [], []
    for action, _ in SCRIPT:
        _, rew, _, _, info = env.step({"player_0": action, "player_1": STAY})
        rewards.append([rew["player_0"], rew["player_1"]])
        infos.append(info)
    return np.array(rewards), infos


def test_scripted_sparse_rewards_and_events():
    rewards, infos = _play_script()
    assert [i["player_0"]["event"] for i in infos] == [e for _, e in SCRIPT]
    assert all(i["player_1"]["event"] == "none" and i["player_1"]["cell"] == -1 for i in infos)
    served = [t for t, (_, e) in enumerate(SCRIPT) if e == "serve_soup"]
    want = np.zeros((len(SCRIPT), 2))
    want[served] = 20.0
    assert np.array_equal(rewards, want)  # no shaping by default
    pots = [i["player_0"] for i in infos if i["player_0"]["event"] == "pot_onion"]
    assert [p["flag_names"] for p in pots] == [["pot_was_empty"], [], ["pot_filled", "cook_started", "all_pots_full"]]
    assert {p["cell"] for p in pots} == {2}  # the pot at (2, 0)
    dish = next(i["player_0"] for i in infos if i["player_0"]["event"] == "pickup_dish_dispenser")
    assert dish["flag_names"] == ["useful_dish"] and dish["shaped_reward"] == 3.0
    assert infos[served[0]]["player_0"]["flag_names"] == ["serve_rewarded"]
    assert infos[served[0]]["player_1"]["sparse_reward"] == 20.0


@pytest.mark.parametrize(("factor", "mode"), [(1.0, "own"), (0.5, "own"), (1.0, "shared")])
def test_scripted_shaping(factor: float, mode: str):
    rewards, _ = _play_script(shaping_factor=factor, shaping_mode=mode)
    shaped = np.array([SHAPED.get(e, 0.0) for _, e in SCRIPT]) * factor
    sparse = np.array([20.0 if e == "serve_soup" else 0.0 for _, e in SCRIPT])
    assert np.allclose(rewards[:, 0], sparse + shaped)
    assert np.allclose(rewards[:, 1], sparse + (shaped if mode == "shared" else 0.0))
    assert rewards[:, 0].sum() == pytest.approx(20 + factor * (3 * 3 + 3 + 5))


def test_gym_shaping_is_the_learners():
    env = OvercookedSingleAgentEnv("cramped_room", partner=_ScriptAgent(), learner_index=1, shaping_factor=1.0)
    env.reset(seed=0)
    rewards, shaped, partner_events = [], [], []
    for _ in SCRIPT:
        _, r, _, _, info = env.step(STAY)
        rewards.append(r)
        shaped.append(info["shaped_reward"])
        partner_events.append(info["events"][0]["event"])
    assert partner_events == [e for _, e in SCRIPT]
    assert sum(rewards) == 20.0 and not any(shaped)  # the partner's shaping is not the learner's
    env = OvercookedSingleAgentEnv("cramped_room", partner=_ScriptAgent(), learner_index=1, shaping_factor=1.0,
                                   shaping_mode="shared")
    env.reset(seed=0)
    assert sum(env.step(STAY)[1] for _ in SCRIPT) == 20.0 + 17.0


class _ScriptAgent(Agent):
    """Plays chef 0's part of SCRIPT (and stays if it is given chef 1)."""

    def reset(self, layout, index) -> None:
        super().reset(layout, index)
        self.t = 0

    def act(self, state, obs) -> np.ndarray:
        action = SCRIPT[self.t][0] if int(self.index[0]) == 0 else STAY
        self.t += 1
        return np.array([action])


def test_shaping_rewards_from_events():
    ev = Events.empty(3)
    ev.code[0] = [EV_POT_ONION, EV_POT_TOMATO]
    ev.code[1] = [EV_PICKUP_DISH_DISPENSER, EV_PICKUP_DISH_DISPENSER]
    ev.flags[1, 0] = F_USEFUL_DISH  # only the first dish pickup was useful
    ev.code[2] = [EV_PICKUP_SOUP_POT, EV_SERVE_SOUP]
    assert np.array_equal(shaping_rewards(ev), [[3, 3], [3, 0], [5, 0]])
    custom = Shaping(ingredient_in_pot=1.0, useful_dish_pickup=2.0, soup_pickup=4.0)
    assert np.array_equal(shaping_rewards(ev, custom), [[1, 1], [2, 0], [4, 0]])
    sparse = np.array([0.0, 0.0, 20.0], np.float32)
    assert np.array_equal(player_rewards(sparse, ev), [[0, 0], [0, 0], [20, 20]])
    assert np.array_equal(player_rewards(sparse, ev, 2.0), [[6, 6], [6, 0], [30, 20]])
    assert np.array_equal(player_rewards(sparse, ev, 1.0, mode="shared"), [[6, 6], [3, 3], [25, 25]])
    with pytest.raises(ValueError, match="shaping mode"):
        player_rewards(sparse, ev, 1.0, mode="both")


# ---- seeding and determinism ----------------------------------------------------------------------

def _rollout(env: OvercookedSingleAgentEnv, seed: int, n: int = 150) -> list:
    obs, info = env.reset(seed=seed)
    out = [obs.tolist(), info["learner_index"]]
    rng = np.random.default_rng(99)
    for _ in range(n):
        obs, r, term, trunc, info = env.step(int(rng.integers(6)))
        out.append((obs.tolist(), r, trunc, info["joint_action"], info["events"]))
    return out


def test_gym_determinism_under_seeds():
    def make():
        return OvercookedSingleAgentEnv("coordination_ring", partner=RandomAgent(), learner_index="random",
                                        shaping_factor=1.0)

    a, b = make(), make()
    assert _rollout(a, 5) == _rollout(b, 5)
    assert _rollout(a, 5) == _rollout(a, 5)  # reseeding restarts the partner's generator too
    assert _rollout(a, 5) != _rollout(a, 6)
    assert {make().reset(seed=s)[1]["learner_index"] for s in range(20)} == {0, 1}


def test_gym_partner_and_learner_index():
    env = OvercookedSingleAgentEnv("cramped_room", partner="stay", learner_index=1)
    env.reset(seed=0)
    assert isinstance(env.partner, StayAgent) and env.partner_index == 0
    _, _, _, _, info = env.step(LEFT)
    assert info["joint_action"] == [STAY, LEFT] and info["learner_index"] == 1
    env.reset(options={"learner_index": 0})
    assert env.step(UP)[4]["joint_action"] == [UP, STAY]
    with pytest.raises(ValueError, match="learner_index"):
        OvercookedSingleAgentEnv("cramped_room", learner_index=2)
    with pytest.raises(ActionError):
        env.step(6)
    with pytest.raises(ActionError):
        env.step(1.5)


def test_bad_arguments():
    with pytest.raises(ValueError, match="observation kind"):
        OvercookedParallelEnv("cramped_room", obs="pixels")
    with pytest.raises(ValueError, match="render_mode"):
        OvercookedParallelEnv("cramped_room", render_mode="window")
    with pytest.raises(ValueError, match="partner"):
        OvercookedSingleAgentEnv("cramped_room", partner="bc")
    env = OvercookedParallelEnv("cramped_room")
    env.reset()
    with pytest.raises(ActionError, match="player_1"):
        env.step({"player_0": STAY})
    with pytest.raises(ActionError, match="out of range"):
        env.step({"player_0": STAY, "player_1": 9})
    with pytest.raises(KeyError):
        env.observation_space("player_2")


# ---- rendering ------------------------------------------------------------------------------------

def test_render_without_the_render_module(monkeypatch):
    monkeypatch.setitem(sys.modules, "mesh.env.render", None)  # makes the import fail
    env = OvercookedParallelEnv("cramped_room", render_mode="ansi")
    env.reset()
    with pytest.raises(MeshError, match="mesh.env.render"):
        env.render()
    assert OvercookedParallelEnv("cramped_room").render() is None


def test_render_uses_the_render_module(monkeypatch):
    fake = types.ModuleType("mesh.env.render")
    calls = []

    def render_ascii(layout, state, game=0):
        calls.append(("ascii", layout.name, int(state.t[game])))
        return "frame"

    def render_png(layout, state, game=0):
        calls.append(("png", layout.name, int(state.t[game])))
        return Image.new("RGBA", (30, 20))

    fake.render_ascii, fake.render_png = render_ascii, render_png
    monkeypatch.setitem(sys.modules, "mesh.env.render", fake)
    env = OvercookedParallelEnv("cramped_room", render_mode="ansi")
    env.reset()
    env.step({"player_0": STAY, "player_1": STAY})
    assert env.render() == "frame"
    genv = OvercookedSingleAgentEnv("cramped_room", render_mode="rgb_array")
    genv.reset(seed=0)
    frame = genv.render()
    assert frame.shape == (20, 30, 3) and frame.dtype == np.uint8
    assert calls == [("ascii", "cramped_room", 1), ("png", "cramped_room", 0)]


# ---- Gymnasium / PettingZoo conventions -----------------------------------------------------------

def test_pettingzoo_env_constructor_and_max_cycles():
    api_test(pettingzoo_env.env(layout="cramped_room", max_cycles=5), num_cycles=12)  # the AEC view passes PettingZoo's test
    par = pettingzoo_env.parallel_env(layout="cramped_room", max_cycles=3)
    par.reset()
    for _ in range(3):
        assert par.agents
        _, _, _, trunc, _ = par.step({"player_0": STAY, "player_1": STAY})
    assert par.agents == [] and all(trunc.values()) and par.max_cycles == 3
    with pytest.raises(ValueError, match="max_cycles"):
        OvercookedParallelEnv("cramped_room", horizon=10, max_cycles=3)


def test_human_render_mode_prints_each_frame(capsys):
    par = OvercookedParallelEnv("cramped_room", render_mode="human", horizon=2)
    par.reset()
    par.step({"player_0": STAY, "player_1": STAY})
    out = capsys.readouterr().out
    assert "cramped_room  t=0" in out and "cramped_room  t=1" in out
    genv = OvercookedSingleAgentEnv("cramped_room", render_mode="human")
    genv.reset(seed=0)
    genv.step(STAY)
    out = capsys.readouterr().out
    assert out.count("cramped_room  t=") == 2 and genv.render() is None
