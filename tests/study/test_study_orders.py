"""Orders in the study (mesh.env.orders): the config, rewards by order on the server, the order sent to
the seer alone, and the orders recorded with the game (steps.order_kind, rounds.orders)."""

from __future__ import annotations

import json

import pytest

from mesh.env.orders import OrderedEngine
from mesh.env.state import INTERACT, SOUP
from mesh.study.config import load_config
from mesh.study.errors import StudyConfigError
from mesh.study.game import Game, engine_for, orders_for
from mesh.study.pairs import PairGame
from mesh.study.runner import dump_toml
from mesh.study.schema import STEP_COLUMNS

ROOM = {"layouts": ["orders_room", "cramped_room"], "agents": ["greedy", "random"], "tutorial_layout": "orders_room"}


def _config(**kw):
    return load_config(None, **{**ROOM, **kw})


def _serve_soup(game, chef: int, soup) -> None:
    """Chef ``chef`` holds ``soup`` (onions, tomatoes) above orders_room's serving window, facing it."""
    lay = game.layout
    game.state.pos[0] = [lay.cell(3, 2), lay.cell(1, 1)] if chef == 0 else [lay.cell(1, 1), lay.cell(3, 2)]
    game.state.ori[0, chef] = 1
    game.state.held[0, chef] = SOUP
    game.state.held_soup[0, chef] = (soup[0], soup[1], 20)


def test_the_config_reads_orders_per_layout_and_refuses_bad_ones(tmp_path):
    cfg = _config(orders={"orders_room": {"seer": "agent", "kinds": ["tomato", "onion"], "value": 30}})
    (spec,) = cfg.orders
    assert cfg.orders_for("orders_room") is spec and cfg.orders_for("cramped_room") is None
    assert spec.seer_chef(agent_index=1) == 1 and spec.seer_chef(agent_index=0) == 0
    assert cfg.public_settings()["orders"] == [{"layout": "orders_room", "seer": "agent",
                                                "kinds": ["tomato", "onion"], "value": 30.0}]
    toml = tmp_path / "study.toml"
    toml.write_text(dump_toml({**ROOM, "orders": {"orders_room": {"seer": 0}}}), encoding="utf-8")
    assert load_config(toml).orders_for("orders_room").seer == 0
    bad = [({"cramped_room": {"kinds": ["tomato"]}}, "no tomato dispenser"),
           ({"orders_room": {"seer": 2}}, "seer must be"),
           ({"counter_circuit": {}}, "plays no such layout"),
           ({"orders_room": {"kinds": ["pasta"]}}, "order kinds"),
           ({"orders_room": {"colour": "red"}}, "unknown setting 'colour'"),
           (["orders_room"], "must be tables")]
    for orders, why in bad:
        with pytest.raises(StudyConfigError, match=why):
            _config(orders=orders)
    with pytest.raises(StudyConfigError, match="pairs play this layout"):
        _config(mode="human-human", orders={"orders_room": {"seer": "human"}})
    assert _config(mode="human-human", orders={"orders_room": {"seer": 1}}).orders_for("orders_room").seer == 1


def test_a_human_agent_round_pays_by_order_and_tells_only_the_seer():
    cfg = _config(orders={"orders_room": {"seer": "human"}})
    sent: list[str] = []
    game = Game(round_id=7, participant_id=1, stage_index=0, stage={"kind": "round"}, layout="orders_room",
                agent="stay", agent_index=1, n_steps=10, step_s=0.1, rules="2019", seed=7, send=sent.append,
                orders=orders_for(cfg, "orders_room", 1))
    assert game.orders is not None and int(game.orders.seer[0]) == 0 == game.human_index
    game.orders.orders[0] = 1  # tomato soup
    _serve_soup(game, 0, (0, 3))
    game.key(INTERACT, " ", 0.0)
    game.tick(0.0)
    assert game.score == 20.0 and game.soups == 1
    (row,) = game.take_rows()
    assert row["order_kind"] == "tomato" and row["reward"] == 20.0 and set(row) >= set(STEP_COLUMNS)
    frame = json.loads(sent[-1])
    assert frame["order"] == game.orders.order_kind(0)  # the order drawn for the next soup
    _serve_soup(game, 0, (3, 0))
    game.orders.orders[0] = 1
    game.key(INTERACT, " ", 0.0)
    game.tick(0.0)
    assert game.score == 20.0 and game.soups == 2  # the onion soup was the wrong one
    stored = game.played(game.controls)
    assert json.loads(stored["orders"]) == {"seer": 0, "kinds": ["onion", "tomato"], "value": 20.0, "seed": 7}


def test_the_agent_seer_gets_the_order_features_and_the_human_never_the_order():
    cfg = _config(orders={"orders_room": {"seer": "agent"}})
    sent: list[str] = []
    game = Game(round_id=8, participant_id=1, stage_index=0, stage={"kind": "round"}, layout="orders_room",
                agent="stay", agent_index=1, n_steps=30, step_s=0.1, rules="2019", seed=8, send=sent.append,
                orders=orders_for(cfg, "orders_room", 1))
    seen = []
    act = game.agent.act
    game.agent.act = lambda state, obs: seen.append(obs.copy()) or act(state, obs)
    for t in range(30):
        if t % 5 == 0:
            _serve_soup(game, 0, (3, 0))  # the human keeps serving: the order keeps being redrawn
            game.key(INTERACT, " ", 0.0)
        game.tick(0.0)
    assert game.orders.served[0] == 6
    assert all("order" not in json.loads(m) for m in sent) and game.message(chef=0) == game.message()
    assert all(o.shape == (1, 2, 98) and not o[0, 0, 96:].any() and o[0, 1, 96:].sum() == 1 for o in seen)
    assert {r["order_kind"] for r in game.take_rows()} <= {"onion", "tomato"}


def test_a_pair_round_sends_the_order_to_the_seers_browser_only():
    cfg = _config(mode="human-human", pair_layouts=["orders_room"], orders={"orders_room": {"seer": 1}})
    a, b = [], []
    game = PairGame(round_ids=[3, 4], participant_ids=[1, 2], stage_indexes=[0, 0], layout="orders_room",
                    n_steps=20, step_s=0.1, rules="2019", sends=[a.append, b.append],
                    orders=orders_for(cfg, "orders_room", None), order_seed=3)
    for t in range(20):
        if t % 4 == 0:
            _serve_soup(game, t // 4 % 2, (0, 3))
            game.sides[t // 4 % 2].key(INTERACT, " ", 0.0)
        game.tick(0.0)
    assert game.soups == 5 and len(a) == len(b) == 20
    assert all("order" not in json.loads(m) for m in a)
    assert all(json.loads(m)["order"] in ("onion", "tomato") for m in b)
    rows = game.take_rows()
    right = sum(r["order_kind"] == "tomato" for r in rows if r["e0"] == 16 or r["e1"] == 16)
    assert game.score == 20.0 * right
    assert json.loads(game.played(game.controls[0])["orders"])["seer"] == 1


def test_rounds_without_orders_are_as_before():
    cfg = _config()
    assert orders_for(cfg, "orders_room", 1) is None
    sent: list[str] = []
    game = Game(round_id=9, participant_id=1, stage_index=0, stage={"kind": "round"}, layout="orders_room",
                agent="stay", agent_index=1, n_steps=3, step_s=0.1, rules="2019", seed=9, send=sent.append)
    game.tick(0.0)
    (row,) = game.take_rows()
    assert row["order_kind"] is None and "orders" not in game.played(game.controls)
    assert json.loads(sent[0]).keys() == {"type", "t", "left", "soups", "state"}
    assert game.engine is engine_for("orders_room", "2019") and not isinstance(game.engine, OrderedEngine)
