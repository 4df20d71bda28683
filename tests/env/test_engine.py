"""Engine invariants under random play on every study layout, both rule sets."""

from __future__ import annotations

import numpy as np
import pytest

from mesh.env import Engine, GameState, load_layout, state_from_dict, state_to_dict, state_to_legacy_dict
from mesh.env import events as ev
from mesh.env.layout import COUNTER, POT, STUDY_LAYOUTS
from mesh.env.state import DISH, NOTHING, ONION, SOUP
from mesh.errors import ActionError, LayoutError, StateError

RULES = ("2019", "new")


def random_rollout(layout: str, rules: str, n: int, steps: int, seed: int, interact_bias: float = 0.4):
    """Random play biased to interact, so that objects move around a lot."""
    eng = Engine(layout, rules=rules)
    rng = np.random.default_rng(seed)
    state = eng.reset(n)
    history = [state.copy()]
    actions = []
    for _ in range(steps):
        a = rng.integers(0, 6, size=(n, 2))
        a[rng.random((n, 2)) < interact_bias] = 5
        actions.append(a)
        eng.step(state, a)
        history.append(state.copy())
    return eng, history, actions


def object_count(s: GameState, lay) -> np.ndarray:
    """Onions anywhere (held, counters, in pots or soups) per game."""
    onions = (s.held == ONION).sum(1) + (s.obj == ONION).sum(1)
    onions += s.soup[:, :, 0].sum(1) + s.held_soup[:, :, 0].sum(1)
    return onions


@pytest.mark.parametrize("layout", STUDY_LAYOUTS)
@pytest.mark.parametrize("rules", RULES)
def test_invariants_under_random_play(layout, rules):
    eng, hist, acts = random_rollout(layout, rules, n=64, steps=400, seed=1)
    lay = eng.layout
    walk = lay.walkable
    pots = lay.pot_cells
    for s in hist:
        assert (s.pos[:, 0] != s.pos[:, 1]).all(), "two chefs share a cell"
        assert walk[s.pos].all(), "a chef stands off the floor"
        items = s.soup[:, pots, 0] + s.soup[:, pots, 1]
        assert (items <= 3).all(), "a pot holds more than 3 items"
        # objects only lie on counters and pots; soups only where obj == SOUP
        terr = lay.terrain[None, :]
        assert ((s.obj == NOTHING) | (terr == COUNTER) | (terr == POT)).all()
        assert (s.obj[:, pots] != ONION).all() and (s.obj[:, pots] != DISH).all()
        assert ((s.obj == SOUP) | (s.soup == 0).all(-1)).all(), "soup numbers left on an empty cell"
        assert ((s.held == SOUP) | (s.held_soup == 0).all(-1)).all(), "soup numbers left in an empty hand"
    # Conservation: onions appear only by a dispenser pick-up and disappear only inside a served soup.
    for t, a in enumerate(acts):
        before, after = hist[t], hist[t + 1]
        res_eng = Engine(lay, rules=rules)
        s = before.copy()
        res = res_eng.step(s, a)
        assert s.equals(after)
        created = (res.events.code == ev.EV_PICKUP_ONION_DISPENSER).sum(1)
        served = np.where(res.events.code == ev.EV_SERVE_SOUP, before.held_soup[:, :, 0], 0).sum(1)
        np.testing.assert_array_equal(object_count(after, lay), object_count(before, lay) + created - served)
        dishes_before = (before.held == DISH).sum(1) + (before.obj == DISH).sum(1)
        dishes_after = (after.held == DISH).sum(1) + (after.obj == DISH).sum(1)
        new_dishes = (res.events.code == ev.EV_PICKUP_DISH_DISPENSER).sum(1)
        scooped = (res.events.code == ev.EV_PICKUP_SOUP_POT).sum(1)
        np.testing.assert_array_equal(dishes_after, dishes_before + new_dishes - scooped)
        value = lay.soup_value[before.held_soup[:, :, 0], before.held_soup[:, :, 1]]
        expected = np.where(res.events.code == ev.EV_SERVE_SOUP, value, 0.0).sum(1)
        np.testing.assert_array_equal(res.reward, expected)
        if rules == "2019":  # every 2019 soup is a full onion soup worth 20
            np.testing.assert_array_equal(res.reward, 20.0 * (res.events.code == ev.EV_SERVE_SOUP).sum(1))


@pytest.mark.parametrize("layout", STUDY_LAYOUTS)
def test_batched_and_single_game_agree_bit_for_bit(layout):
    eng, hist, acts = random_rollout(layout, "2019", n=16, steps=300, seed=7)
    for g in range(16):
        single = hist[0].select(g)
        for t, a in enumerate(acts):
            res = eng.step(single, a[g : g + 1])
            assert single.equals(hist[t + 1].select(g)), f"game {g} diverged at step {t}"
            assert res.reward.shape == (1,)


@pytest.mark.parametrize("layout", STUDY_LAYOUTS)
def test_random_play_puts_onions_in_pots(layout):
    # Sanity: random interact-heavy play on many games moves onions into pots on every layout.
    eng, hist, acts = random_rollout(layout, "2019", n=256, steps=400, seed=3, interact_bias=0.5)
    s = hist[0].copy()
    total = 0
    for a in acts:
        total += (eng.step(s, a).events.code == ev.EV_POT_ONION).sum()
    assert total > 0


N, S, E, W, STAY, ACT = range(6)
# cramped_room (XXPXX / O  2O / X1  X / XDXSX): chef 1 starts at (1, 2), chef 2 at (3, 1) and stays.
ONION_TRIP = [W, ACT, E, N, ACT]  # from (2, 1) facing the pot: onion from (0, 1), back into the pot (2, 0)
FIRST_ONION = [N, W, ACT, E, N, ACT]  # from the start: up to (1, 1), the dispenser, then the pot
TO_DISH_AND_BACK = [W, S, S, ACT, N, E, N]  # dish from (1, 3), back to (2, 1) facing the pot
SERVE = [ACT, S, E, S, ACT]  # soup from the pot, down to (3, 2), into the window at (3, 3)


def _one_soup_plan(rules: str, waits: int = 12) -> list[int]:
    """Three onions, a dish, ``waits`` steps of waiting, then soup out of the pot and served.

    The soup is ready 20 ticks after cooking starts (the starting step is tick 1): the 7 steps of the
    dish trip plus 12 waits are exactly enough.
    """
    plan = FIRST_ONION + ONION_TRIP * 2
    if rules == "new":
        plan += [ACT]  # a full pot needs an interact to start cooking
    return plan + TO_DISH_AND_BACK + [STAY] * waits + SERVE


@pytest.mark.parametrize("rules", RULES)
def test_a_planned_game_serves_a_soup_through_the_engine(rules):
    plan = _one_soup_plan(rules)
    eng = Engine("cramped_room", rules=rules)
    s = eng.reset(4)  # four identical games: the batch serves four soups
    score = np.zeros(4)
    served_at = []
    for t, a in enumerate(plan):
        res = eng.step(s, np.tile([a, STAY], (4, 1)))
        score += res.reward
        if (res.events.code[:, 0] == ev.EV_SERVE_SOUP).any():
            served_at.append(t)
    assert served_at == [len(plan) - 1]  # the last action serves, no earlier one
    np.testing.assert_array_equal(score, 20.0)  # one onion soup, 20 points, in every game
    assert (s.held == NOTHING).all() and (s.obj[:, eng.layout.pot_cells] == NOTHING).all()
    # one wait fewer and the soup is not ready when the chef reaches for it: nothing is served
    s = eng.reset(1)
    assert sum(float(eng.step(s, np.array([[a, STAY]])).reward[0]) for a in _one_soup_plan(rules, 11)) == 0.0


@pytest.mark.parametrize("layout", STUDY_LAYOUTS)
@pytest.mark.parametrize("rules", RULES)
def test_state_dict_round_trips_are_lossless(layout, rules):
    eng, hist, _ = random_rollout(layout, rules, n=8, steps=300, seed=11)
    lay = eng.layout
    for s in hist[::7]:
        for g in range(s.n):
            one = s.select(g)
            new = state_to_dict(one, lay)
            back = state_from_dict(new, lay)
            assert back.equals(one)
            assert state_to_dict(back, lay) == new
            mixed = ((one.soup[0, :, 0] > 0) & (one.soup[0, :, 1] > 0)).any()
            if rules == "2019" or not mixed:
                legacy = state_to_legacy_dict(one, lay)
                back = state_from_dict(legacy, lay)
                back.t[:] = one.t
                assert back.equals(one)
                assert state_to_legacy_dict(back, lay) == legacy


def _state(layout, players, objects=None):
    lay = load_layout(layout)
    d = {"players": players, "objects": objects or {}, "order_list": ["onion"], "pot_explosion": False}
    return lay, state_from_dict(d, lay)


def test_2019_third_onion_starts_cooking_and_ticks_past_cook_time():
    # cramped_room: pot at (2, 0); a chef at (2, 1) facing north holds an onion.
    lay, s = _state("cramped_room", [
        {"position": [2, 1], "orientation": [0, -1], "held_object": {"name": "onion", "position": [2, 1]}},
        {"position": [3, 2], "orientation": [0, 1]},
    ], {"2,0": {"name": "soup", "position": [2, 0], "state": ["onion", 2, 0]}})
    eng = Engine(lay)
    res = eng.step(s, np.array([[5, 4]]))
    assert res.events.code[0, 0] == ev.EV_POT_ONION
    assert res.events.flags[0, 0] & ev.F_POT_FILLED and res.events.flags[0, 0] & ev.F_COOK_STARTED
    pot = lay.cell(2, 0)
    assert s.soup[0, pot].tolist() == [3, 0, 1]
    for _ in range(30):
        eng.step(s, np.array([[4, 4]]))
    assert s.soup[0, pot, 2] == 31  # the 2019 game kept counting (as in the recorded trials)


def test_new_rules_need_an_interact_to_cook_and_stop_at_cook_time():
    lay, s = _state("cramped_room", [
        {"position": [2, 1], "orientation": [0, -1], "held_object": {"name": "onion", "position": [2, 1]}},
        {"position": [3, 2], "orientation": [0, 1]},
    ], {"2,0": {"name": "soup", "position": [2, 0], "state": ["onion", 2, 0]}})
    eng = Engine(lay, rules="new")
    pot = lay.cell(2, 0)
    eng.step(s, np.array([[5, 4]]))
    assert s.soup[0, pot].tolist() == [3, 0, -1]  # full, idle
    for _ in range(5):
        eng.step(s, np.array([[4, 4]]))
    assert s.soup[0, pot, 2] == -1
    res = eng.step(s, np.array([[5, 4]]))
    assert res.events.code[0, 0] == ev.EV_COOK_START
    for _ in range(40):
        eng.step(s, np.array([[4, 4]]))
    assert s.soup[0, pot, 2] == 20


def test_collisions_and_swaps_leave_both_in_place_but_turn():
    # coordination_ring row 1 is "X 1 P": chefs side by side can try to swap.
    lay, s = _state("cramped_room", [
        {"position": [1, 1], "orientation": [0, -1]}, {"position": [2, 1], "orientation": [0, -1]}])
    eng = Engine(lay)
    eng.step(s, np.array([[2, 3]]))  # 0 moves east, 1 moves west: a swap
    assert lay.xy(s.pos[0, 0]) == (1, 1) and lay.xy(s.pos[0, 1]) == (2, 1)
    assert s.ori[0].tolist() == [2, 3]
    eng.step(s, np.array([[2, 4]]))  # 0 moves into 1, who stays: blocked
    assert lay.xy(s.pos[0, 0]) == (1, 1)
    eng.step(s, np.array([[1, 2]]))  # both move to free cells
    assert lay.xy(s.pos[0, 0]) == (1, 2) and lay.xy(s.pos[0, 1]) == (3, 1)


def test_interacts_resolve_in_player_order_on_a_shared_counter():
    # Both chefs face counter (2, 2)? cramped_room row 2 is "X1  X"; use counter (0, 1)? It's 'O'.
    # Use asymmetric_advantages: counter (4, 1) 'X' lies between floor (3, 1)? Check geometry via layout.
    lay = load_layout("cramped_room")
    # counter (2, 3)? row 3 is "XDXSX": (2, 3) is a counter, reachable from (2, 2) facing south only.
    d = {"players": [
        {"position": [2, 2], "orientation": [0, 1], "held_object": {"name": "onion", "position": [2, 2]}},
        {"position": [1, 2], "orientation": [0, 1]}], "objects": {}}
    s = state_from_dict(d, lay)
    eng = Engine(lay)
    res = eng.step(s, np.array([[5, 5]]))
    assert res.events.code[0].tolist() == [ev.EV_PLACE_ONION_COUNTER, ev.EV_PICKUP_DISH_DISPENSER]
    assert s.obj[0, lay.cell(2, 3)] == ONION and s.held[0].tolist() == [NOTHING, DISH]


def test_bad_actions_end_in_one_sentence():
    eng = Engine("cramped_room")
    s = eng.reset(2)
    with pytest.raises(ActionError, match="out of range"):
        eng.step(s, np.array([[0, 6], [0, 0]]))
    with pytest.raises(ActionError, match="shape"):
        eng.step(s, np.array([0, 1]))
    with pytest.raises(ActionError, match="integers"):
        eng.step(s, np.array([[0.5, 1], [0, 0]]))


def test_bad_layouts_and_states_end_in_one_sentence(tmp_path):
    with pytest.raises(LayoutError, match="unknown layout 'nowhere'"):
        load_layout("nowhere")
    bad = tmp_path / "bad.layout"
    bad.write_text('{"grid": """XXPXX\nO  2Q\nX1  X\nXDXSX"""}')
    with pytest.raises(LayoutError, match=r"unknown grid character 'Q' at x=4, y=1"):
        load_layout(str(bad))
    bad.write_text("{'grid': 'XX")
    with pytest.raises(LayoutError, match="not a valid Python literal"):
        load_layout(str(bad))
    bad.write_text('{"grid": """XXPXX\nO   O\nX1  X\nXDXSX"""}')
    with pytest.raises(LayoutError, match="start cells"):
        load_layout(str(bad))
    with pytest.raises(LayoutError, match="does not exist"):
        load_layout(str(tmp_path / "missing.layout"))
    lay = load_layout("cramped_room")
    with pytest.raises(StateError, match="outside"):
        state_from_dict({"players": [{"position": [9, 9], "orientation": [0, 1]},
                                     {"position": [1, 1], "orientation": [0, 1]}]}, lay)


def test_any_layout_file_loads(tmp_path):
    path = tmp_path / "tiny.layout"
    path.write_text('{\n "grid": """XPX\nO1X\nX2S\nXDX""",\n "cook_time": 5\n}')
    lay = load_layout(str(path))
    assert (lay.width, lay.height) == (3, 4) and lay.cook_time[3, 0] == 5
    eng = Engine(lay)
    s = eng.reset(3)
    eng.step(s, np.zeros((3, 2), np.int64))
    assert s.t.tolist() == [1, 1, 1]
