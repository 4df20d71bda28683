"""Tests for mesh.env.orders: rewards by order, redrawn orders, the seer's features, the order card."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from mesh.env import Engine, featurize, load_layout
from mesh.env.events import EV_NOOP, EV_POT_TOMATO, EV_SERVE_SOUP, F_COOK_STARTED
from mesh.env.layout import parse_layout
from mesh.env.orders import OrderedEngine, order_features, with_order_features
from mesh.env.render import render_ascii, render_gif, render_png
from mesh.env.state import INTERACT, ONION, SOUP, STAY, TOMATO

# orders_room:  XXPXX / O  2T / X1  X / XDXSX  (onion dispenser west, tomato dispenser east)
SOUTH = 1


@pytest.fixture()
def eng():
    return OrderedEngine("orders_room", seer=0)


def _holding_soup(eng: OrderedEngine, n: int, soup, seed: int = 0):
    """N games; chef 0 stands above the serving window facing it, holding ``soup`` (onions, tomatoes)."""
    state = eng.reset(n, seed=seed)
    lay = eng.layout
    state.pos[:, 0] = lay.cell(3, 2)
    state.ori[:, 0] = SOUTH
    state.held[:, 0] = SOUP
    state.held_soup[:, 0] = (soup[0], soup[1], 20)
    return state


def _serve(eng: OrderedEngine, state):
    return eng.step(state, np.tile([INTERACT, STAY], (state.n, 1)))


def _draws(seed: int, n: int, k: int, kinds: int = 2) -> np.ndarray:
    """The first ``k`` orders of each of ``n`` games, drawn as the docstring says: (n, k)."""
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]
    return np.array([[int(r.integers(kinds)) for _ in range(k)] for r in rngs])


def test_the_ordered_soup_pays_and_the_order_is_redrawn(eng):
    state = _holding_soup(eng, 1, (3, 0), seed=5)
    eng.orders[0] = 0  # onion soup ordered
    res = _serve(eng, state)
    assert res.events.code[0, 0] == EV_SERVE_SOUP
    assert res.reward.tolist() == [20.0] and res.right.tolist() == [1] and res.wrong.tolist() == [0]
    assert eng.served.tolist() == [1]
    assert int(eng.orders[0]) == _draws(5, 1, 2)[0, 1]  # the game's second draw
    state.held[0, 0], state.held_soup[0, 0] = SOUP, (0, 3, 25)
    eng.orders[0] = 1  # tomato soup ordered
    assert _serve(eng, state).reward.tolist() == [20.0]


@pytest.mark.parametrize(("soup", "order"), [((0, 3), 0), ((3, 0), 1), ((2, 1), 0), ((1, 2), 1), ((1, 0), 0)])
def test_a_wrong_or_mixed_soup_pays_nothing_and_redraws(eng, soup, order):
    state = _holding_soup(eng, 1, soup, seed=2)
    eng.orders[0] = order
    res = _serve(eng, state)
    assert res.events.code[0, 0] == EV_SERVE_SOUP
    assert res.reward.tolist() == [0.0] and res.right.tolist() == [0] and res.wrong.tolist() == [1]
    assert eng.served.tolist() == [1] and int(eng.orders[0]) == _draws(2, 1, 2)[0, 1]


def test_two_soups_in_one_step_are_judged_in_player_order():
    lay = parse_layout("XXPXX\nO   T\nX12 X\nXSSDX", name="two_windows")
    eng = OrderedEngine(lay, seer=1)
    state = eng.reset(1, seed=9)
    state.ori[0] = SOUTH  # both chefs face a serving window
    state.held[0] = SOUP
    state.held_soup[0] = [(3, 0, 20), (0, 3, 20)]
    drawn = _draws(9, 1, 3)[0]
    eng.orders[0] = 0  # chef 0's onion soup is right; chef 1's tomato soup meets the redrawn order
    res = eng.step(state, [[INTERACT, INTERACT]])
    assert res.events.code[0].tolist() == [EV_SERVE_SOUP, EV_SERVE_SOUP]
    tomato_next = int(drawn[1] == 1)
    assert res.right.tolist() == [1 + tomato_next] and res.wrong.tolist() == [1 - tomato_next]
    assert res.reward.tolist() == [20.0 * (1 + tomato_next)]
    assert int(eng.orders[0]) == drawn[2] and eng.served.tolist() == [2]


def test_orders_are_reproducible_by_seed_and_independent_per_game(eng):
    a = OrderedEngine("orders_room", seer=0)
    b = OrderedEngine("orders_room", seer=0)
    sa, sb = _holding_soup(a, 64, (3, 0), seed=11), _holding_soup(b, 64, (3, 0), seed=11)
    seen_a, seen_b = [a.orders.copy()], [b.orders.copy()]
    for _ in range(4):
        for eng_, st, seen in ((a, sa, seen_a), (b, sb, seen_b)):
            st.held[:, 0], st.held_soup[:, 0] = SOUP, (3, 0, 20)
            _serve(eng_, st)
            seen.append(eng_.orders.copy())
    assert np.array_equal(np.stack(seen_a), np.stack(seen_b))
    assert np.array_equal(np.stack(seen_a).T, _draws(11, 64, 5))
    assert 0 < np.stack(seen_a).mean() < 1  # both kinds come up
    other = OrderedEngine("orders_room", seer=0)
    other.reset(64, seed=12)
    assert not np.array_equal(other.orders, seen_a[0])
    # game 3's orders do not depend on what the other games do: one game served, the rest idle
    c = OrderedEngine("orders_room", seer=0)
    sc = _holding_soup(c, 64, (3, 0), seed=11)
    sc.held[np.arange(64) != 3, 0] = 0
    _serve(c, sc)
    assert int(c.orders[3]) == int(seen_a[1][3]) and np.array_equal(np.delete(c.orders, 3), np.delete(seen_a[0], 3))


def test_the_order_feature_is_one_hot_for_the_seer_and_zero_for_the_other():
    orders = np.array([0, 1, 1, 0])
    f = order_features(orders, seer=1)
    assert f.shape == (4, 2, 2) and f.dtype == np.float32
    assert not f[:, 0].any()
    assert np.array_equal(f[:, 1], np.eye(2, dtype=np.float32)[orders])
    per_game = order_features(orders, seer=np.array([0, 1, 0, 1]))
    assert per_game[[0, 2], 0].tolist() == [[1, 0], [0, 1]] and not per_game[[0, 2], 1].any()
    assert per_game[[1, 3], 1].tolist() == [[0, 1], [1, 0]] and not per_game[[1, 3], 0].any()
    with pytest.raises(ValueError, match="seer"):
        order_features(orders, seer=2)


def test_order_features_append_to_the_96_features_without_changing_them():
    eng = OrderedEngine("orders_room", seer=0)
    state = eng.reset(8, seed=3)
    plain = featurize(eng.layout, state)
    obs = eng.featurize(state)
    assert plain.shape == (8, 2, 96) and obs.shape == (8, 2, 98)
    assert np.array_equal(obs[:, :, :96], plain)
    assert np.array_equal(obs[:, :, 96:], order_features(eng.orders, 0))
    assert np.array_equal(with_order_features(plain, eng.orders, 0), obs)
    assert np.array_equal(featurize(eng.layout, state), plain)  # featurize itself is as it was


def test_the_plain_engine_is_unchanged_by_the_order_layer():
    """Random play through both: the same states and events; the plain engine keeps its own rewards."""
    layout = load_layout("orders_room")
    plain, ordered = Engine(layout), OrderedEngine(layout, seer=0)
    sp, so = plain.reset(256), ordered.reset(256, seed=0)
    rng = np.random.default_rng(0)
    total_plain = total_right = total_wrong = 0.0
    for _ in range(600):
        acts = rng.integers(0, 6, (256, 2))
        rp = plain.step(sp, acts)
        ro = ordered.step(so, acts)
        assert sp.equals(so)
        assert np.array_equal(rp.events.code, ro.events.code)
        assert np.array_equal(ro.reward, 20.0 * ro.right)
        served = (rp.events.code == EV_SERVE_SOUP).sum(axis=1)
        assert np.array_equal(ro.right + ro.wrong, served)
        total_plain += float(rp.reward.sum())
        total_right += float(ro.right.sum())
        total_wrong += float(ro.wrong.sum())
    assert total_right + total_wrong > 0  # random play did deliver soups
    # orders_room's own orders list both soups: the plain engine paid 20 for every delivered soup
    assert total_plain == 20.0 * (total_right + total_wrong)
    # and a plain game of cramped_room pays the onion soup as before
    cramped = Engine("cramped_room")
    st = cramped.reset(1)
    st.pos[0, 0], st.ori[0, 0], st.held[0, 0], st.held_soup[0, 0] = cramped.layout.cell(3, 2), SOUTH, SOUP, (3, 0, 20)
    assert cramped.step(st, [[INTERACT, STAY]]).reward.tolist() == [20.0]


def test_tomato_soups_cook_by_themselves_and_never_mix_under_the_2019_rules(eng):
    state = eng.reset(1, seed=0)
    lay, pot = eng.layout, eng.layout.cell(2, 0)
    state.pos[0, 0], state.ori[0, 0] = lay.cell(2, 1), 0  # chef 0 faces the pot
    state.pos[0, 1] = lay.cell(1, 2)
    state.obj[0, pot], state.soup[0, pot] = SOUP, (0, 2, -1)
    state.held[0, 0] = ONION
    assert eng.step(state, [[INTERACT, STAY]]).events.code[0, 0] == EV_NOOP  # no onion into tomatoes
    state.held[0, 0] = TOMATO
    res = eng.step(state, [[INTERACT, STAY]])
    assert res.events.code[0, 0] == EV_POT_TOMATO and res.events.flags[0, 0] & F_COOK_STARTED
    assert state.soup[0, pot].tolist() == [0, 3, 1]
    for _ in range(int(lay.cook_time[0, 3])):
        eng.step(state, [[STAY, STAY]])
    assert state.soup[0, pot, 2] == int(lay.cook_time[0, 3]) + 1  # the 2019 tick keeps counting


def test_the_order_card_appears_only_for_the_seer_view():
    eng = OrderedEngine("orders_room", seer=1)
    state = eng.reset(1, seed=4)
    eng.orders[0] = 1
    lay = eng.layout
    assert eng.seen_order(0, 1) == "tomato" and eng.seen_order(0, 0) is None
    assert eng.seen_order(0, "observer") is None and eng.seen_order(0, "observer", observer=True) == "tomato"
    plain = render_png(lay, state, scale=30)
    seer = render_png(lay, state, scale=30, order=eng.seen_order(0, 1))
    other = render_png(lay, state, scale=30, order=eng.seen_order(0, 0))
    assert other.tobytes() == plain.tobytes()
    assert seer.height > plain.height and seer.crop((0, seer.height - plain.height, *seer.size)).tobytes() == \
        plain.tobytes()  # the kitchen under the card's band is the plain kitchen
    onion = render_png(lay, state, scale=30, order="onion")
    assert onion.tobytes() != seer.tobytes()
    text_seer = render_ascii(lay, state, order=eng.seen_order(0, 1))
    text_other = render_ascii(lay, state, order=eng.seen_order(0, 0))
    assert "order: tomato soup (3 tomatoes)" in text_seer.splitlines()
    assert text_other == render_ascii(lay, state) and "order:" not in text_other
    with pytest.raises(ValueError, match="unknown order"):
        render_png(lay, state, scale=30, order="pasta")


def test_gif_frames_carry_the_card_for_the_seer(tmp_path):
    eng = OrderedEngine("orders_room", seer=0)
    state = eng.reset(1, seed=4)
    frames = [state.copy(), state.copy()]
    path = render_gif(eng.layout, frames, tmp_path / "o.gif", scale=30, orders=["onion", None], captions=False)
    plain = render_gif(eng.layout, frames, tmp_path / "p.gif", scale=30, captions=False)
    with Image.open(path) as a, Image.open(plain) as b:
        assert a.height == b.height + round(30 * 0.9) and a.n_frames == 2
    with pytest.raises(ValueError, match="orders"):
        render_gif(eng.layout, frames, tmp_path / "x.gif", orders=["onion"])
