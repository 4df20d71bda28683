"""The hidden-order kitchens (signal_*) in the study: orders from the layout, the seats they fix, the
testbed's partner as the agent, the events a simulated participant's agent observes, the subtasks
with the ingredient kind and the trial store with orders."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mesh.data.subtasks import SUBTASKS, annotate, tomato_soups
from mesh.data.trials import Trial, read_store, save_store
from mesh.env import events as ev
from mesh.env.engine import Engine
from mesh.env.layout import load_layout
from mesh.env.state import INTERACT, SOUP, SOUTH, STAY
from mesh.experiments.hidden.kitchens import kitchen
from mesh.experiments.hidden.partners import CONVENTION
from mesh.study.bot import DEFAULT_HUMAN_AGENT, TESTBED_AGENTS, Bot
from mesh.study.config import load_config
from mesh.study.design import plan_for, plan_report
from mesh.study.errors import StudyConfigError
from mesh.study.frame_events import FrameStepper, order_obs
from mesh.study.game import Game, orders_for

TESTBED = {"layouts": ["signal_split", "signal_ring"], "agents": ["signal-cook:adaptive", "signal-cook:coin"],
           "tutorial_layout": "signal_split", "tutorial_agent": "signal-cook:adaptive"}


def _serving(state, lay, soup) -> None:
    """Chef 1 holds ``soup`` (onions, tomatoes) above signal_split's serving window, facing it."""
    state.pos[0, 1], state.ori[0, 1] = lay.cell(4, 3), SOUTH
    state.held[0, 1] = SOUP
    state.held_soup[0, 1] = (soup[0], soup[1], 20)


def test_a_hidden_order_kitchen_brings_its_orders_and_fixes_the_seats():
    cfg = load_config(None, layouts=["signal_split", "cramped_room"], agents=["stay"], labels=["A"])
    spec = cfg.orders_for("signal_split")
    assert (spec.seer, spec.chef, spec.kinds, spec.value) == ("human", 1, ("onion", "tomato"), 20.0)
    assert cfg.orders_for("cramped_room") is None and cfg.orders == ()
    assert cfg.agent_seat("signal_split", 1) == 0 and cfg.agent_seat("cramped_room", 1) == 1
    assert orders_for(cfg, "signal_split", 0).seer.tolist() == [1]  # the participant, in chef 1's seat, sees
    rounds = {s["layout"]: s["agent_index"] for s in plan_for(cfg, 0) if s["kind"] == "round"}
    assert rounds == {"signal_split": 0, "cramped_room": 1}
    assert cfg.public_settings()["orders"] == [{"layout": "signal_split", "seer": "human",
                                                "kinds": ["onion", "tomato"], "value": 20.0, "chef": 1}]

    table = load_config(None, **TESTBED, orders={"signal_split": {"seer": "agent", "value": 30}})
    over = table.orders_for("signal_split")
    assert (over.seer, over.chef, over.kinds, over.value) == ("agent", 1, ("onion", "tomato"), 30.0)
    assert table.agent_seat("signal_split", 0) == 1 and table.agent_seat("signal_ring", 1) == 0
    free = load_config(None, **TESTBED, orders={"signal_split": {"seer": 0}})
    assert free.agent_seat("signal_split", 1) == 1 and free.orders_for("signal_split").seer_chef(1) == 0

    pairs = load_config(None, mode="human-human", pair_layouts=["signal_split"], layouts=["signal_split"])
    assert pairs.orders_for("signal_split").seer_chef(None) == 1
    with pytest.raises(StudyConfigError, match="orders fix the seats"):
        load_config(None, **TESTBED, counterbalance_agent_index=True)
    with pytest.raises(StudyConfigError, match="order kinds"):
        load_config(None, **TESTBED, orders={"signal_split": {"kinds": ["pasta"]}})

    rep = plan_report(load_config(None, **TESTBED), 8)  # the cooks always in chef 0: still balanced
    assert all(rep["balanced"].values()) and rep["counts"]["agent_index"] == {
        "0|signal-cook:adaptive": 16, "0|signal-cook:coin": 16}
    assert {s["agent_index"] for p in rep["plans"] for s in p["rounds"]} == {0}


def test_the_testbed_partner_as_the_agent_sees_the_order_and_signals_it():
    cfg = load_config(None, layouts=["signal_split"], agents=["signal:left-onion-test0"], labels=["A"],
                      orders={"signal_split": {"seer": "agent"}})
    ai = cfg.agent_seat("signal_split", 0)
    sent: list[str] = []
    game = Game(round_id=5, participant_id=1, stage_index=0, stage={"kind": "round"}, layout="signal_split",
                agent="signal:left-onion-test0", agent_index=ai, n_steps=40, step_s=0.1, rules="2019", seed=5,
                send=sent.append, orders=orders_for(cfg, "signal_split", ai))
    assert ai == 1 and game.human_index == 0 and game.seen_order(0) is None and game.seen_order(1) is not None
    first = game.orders.orders[0]
    cells = set()
    for _ in range(40):
        game.tick(0.0)
        cells.add(int(game.state.pos[0, 1]))
    assert kitchen("signal_split").signal_cells[CONVENTION[0][first]] in cells  # left for onion, right for tomato
    assert all("order" not in json.loads(m) for m in sent)  # the participant cooks: never told the order


def test_a_bot_finds_the_steps_events_and_whether_the_soup_was_the_order():
    lay = load_layout("signal_split")
    eng = Engine(lay)
    before = eng.reset(1)
    _serving(before, lay, (0, 3))
    after = before.copy()
    eng.step(after, np.array([[STAY, INTERACT]]))
    stepper = FrameStepper(lay)
    right = stepper.between(before, after, own=1, own_action=INTERACT, order="tomato")
    assert right.events.code[0, 1] == ev.EV_SERVE_SOUP and right.right.tolist() == [1] and right.reward[0] == 20
    wrong = stepper.between(before, after, own=1, own_action=INTERACT, order="onion")
    assert wrong.right.tolist() == [0] and wrong.wrong.tolist() == [1] and wrong.reward[0] == 0
    assert not hasattr(stepper.between(before, after), "right")  # no order known: the engine's result
    jumped = after.copy()
    jumped.pos[0, 0] = lay.cell(1, 3)  # no action reaches it
    assert stepper.between(before, jumped) is None
    obs = order_obs(lay, before, 1, "tomato", ("onion", "tomato"))
    assert obs.shape == (1, 2, 98) and obs[0, 1, 96:].tolist() == [0, 1] and not obs[0, 0, 96:].any()
    assert not order_obs(lay, before, 0, None, ("onion", "tomato"))[0, :, 96:].any()

    bot = Bot("http://127.0.0.1:1")
    assert bot.agent_name(lay, 1) == TESTBED_AGENTS["seer"] and bot.agent_name(lay, 0) == TESTBED_AGENTS["cook"]
    assert bot.agent_name(load_layout("orders_room"), 0) == DEFAULT_HUMAN_AGENT
    assert Bot("http://127.0.0.1:1", human_agent="random").agent_name(lay, 1) == "random"


def test_tomato_soups_get_their_own_subtasks_and_onion_soups_keep_the_2019_names():
    codes = np.array([[ev.EV_PICKUP_SOUP_POT, ev.EV_SERVE_SOUP], [ev.EV_POT_TOMATO, ev.EV_SERVE_SOUP]], np.int8)
    cells = np.zeros((2, 2), np.int16)
    before = np.zeros((2, 2, 3), np.int64)
    after = np.zeros((2, 2, 3), np.int64)
    after[0, 0] = (0, 3, 20)  # chef 0 scoops a tomato soup
    before[0, 1] = (3, 0, 20)  # chef 1 serves an onion soup
    before[1, 1] = (0, 3, 20)  # then a tomato soup
    mask = tomato_soups(codes, before, after)
    assert mask.tolist() == [[True, False], [False, True]]
    names = [r[2] for r in annotate(codes, cells, 5, mask)]
    assert names == ["pickup_tomato_soup", "serve_soup", "place_tomato", "serve_tomato_soup"]
    plain = [r[2] for r in annotate(codes, cells, 5)]  # the 2019 call: no soup kinds, the 2019 names
    assert plain == ["pickup_soup", "serve_soup", "place_tomato", "serve_soup"] and "serve_soup" in SUBTASKS


def test_the_trial_store_keeps_orders_and_leaves_trials_without_them_as_they_were(tmp_path):
    lay = load_layout("signal_split")
    states = Engine(lay).reset(3)

    def trial(name: str, **orders) -> Trial:
        return Trial(layout="signal_split", trial_id=name, split="study", worker=1, grid=lay.grid,
                     actions=np.zeros((2, 2), np.int8), time_elapsed=np.zeros(2, np.float32),
                     timestamps=np.zeros(2), recorded_reward=np.zeros(2, np.float32), score=0, states=states,
                     **orders)

    kept = trial("a", orders=np.array([1, 0], np.int8), order_seer=1, order_kinds=("onion", "tomato"),
                 order_value=30.0, order_seed=7)
    save_store([kept, trial("b")], tmp_path / "t.npz")
    a, b = read_store(tmp_path / "t.npz")
    assert a.orders.tolist() == [1, 0] and a.order_settings() == {"seer": 1, "kinds": ["onion", "tomato"],
                                                                  "value": 30.0, "seed": 7}
    assert b.orders is None and not b.has_orders and b.order_settings() is None
    with np.load(tmp_path / "t.npz") as z:
        meta = json.loads(str(z["meta"]))["trials"]
        assert "orders" in meta[0] and "orders" not in meta[1] and "1/orders" not in z.files
