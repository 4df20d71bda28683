"""One Agent interface: every registered agent honours reset(layout, index, n), act, observe,
action_probs and beliefs (:class:`mesh.env.agent.Agent`)."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from mesh.agents import Agent, agent_names, make_agent
from mesh.agents.library import load
from mesh.agents.registry import agent_layouts
from mesh.env import Engine, featurize, load_layout
from mesh.env.orders import OrderedEngine
from mesh.env.state import N_ACTIONS, STAY
from mesh.errors import ArtifactError

LAYOUT = "cramped_room"
GT_LAYOUT = "forced_coordination"  # the layout whose ground-truth pool and responses are shipped
# a prefixed name needs its argument
ARGS = {"bc": "bc:0", "strategy": "strategy:0", "gt": "gt:test", "gt_br": "gt_br:0"}


def _name(base: str) -> str:
    if base == "h_chef":
        return "h_chef:" + load("h_population", LAYOUT).members[0]
    return ARGS.get(base, base)


@pytest.fixture(scope="module")
def layout():
    return load_layout(LAYOUT)


def _seated(base: str) -> bool:
    return agent_layouts(base) is not None


@pytest.mark.parametrize("base", [b for b in agent_names() if not _seated(b)])
def test_every_registered_agent_honours_the_agent_interface(base: str):
    layout = load_layout(GT_LAYOUT if base.startswith("gt") else LAYOUT)
    agent = make_agent(_name(base), layout, seed=3)
    assert isinstance(agent, Agent)
    params = inspect.signature(agent.reset).parameters
    assert list(params)[:3] == ["layout", "index", "n"] and params["n"].default is None

    n = 4
    agent.reset(layout, 0, n=4)  # one seat for all n games
    assert agent.n == n and (agent.index == 0).all()
    eng = Engine(layout)
    state = eng.reset(n)
    joint = np.full((n, 2), STAY, np.int64)
    for _ in range(12):
        obs = featurize(layout, state)
        probs = agent.action_probs(state, obs)
        assert probs.shape == (n, N_ACTIONS) and (probs >= 0).all()
        np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-6)
        actions = np.asarray(agent.act(state, obs))
        assert actions.shape == (n,) and ((actions >= 0) & (actions < N_ACTIONS)).all()
        joint[:, 0] = actions
        res = eng.step(state, joint)
        agent.observe(joint.copy(), res)
        beliefs = agent.beliefs()
        assert beliefs is None or (beliefs.shape[0] == n and np.allclose(beliefs.sum(axis=1), 1.0))

    agent.reset(layout, np.array([0, 1, 1, 0]))  # a seat per game
    state = eng.reset(n)
    obs = featurize(layout, state)
    assert agent.n == n and agent.index.tolist() == [0, 1, 1, 0]
    assert agent.action_probs(state, obs).shape == (n, N_ACTIONS)
    assert np.asarray(agent.act(state, obs)).shape == (n,)


def test_the_scripted_cook_acts_only_where_its_action_probs_allow(layout):
    # GreedyAgent draws its actions itself; action_probs must describe that draw
    agent = make_agent("greedy", layout, seed=0, epsilon=0.0)
    agent.reset(layout, 0, n=8)
    eng = Engine(layout)
    state = eng.reset(8)
    other = make_agent("greedy", layout, seed=1)
    other.reset(layout, 1, n=8)
    joint = np.zeros((8, 2), np.int64)
    for _ in range(200):
        obs = featurize(layout, state)
        probs = agent.action_probs(state, obs)
        joint[:, 0] = agent.act(state, obs)
        joint[:, 1] = other.act(state, obs)
        assert (probs[np.arange(8), joint[:, 0]] > 0).all()
        eng.step(state, joint)


@pytest.mark.parametrize("base", [b for b in agent_names() if _seated(b)])
def test_every_agent_of_a_hidden_order_kitchen_honours_the_agent_interface_in_its_seat(base: str):
    # agents registered for the testbed's kitchens: on those with hidden orders the seer (a partner) sees
    # the order features; on the handover kitchens (no orders) the partner is chef 1, the cook chef 0
    layout = load_layout(agent_layouts(base)[0])
    partner = base in ("signal", "signal-switch", "handover", "handover-switch")
    ordered = layout.order_seer >= 0
    seat = (layout.order_seer if partner else 1 - layout.order_seer) if ordered else int(partner)
    name = {"signal": "signal:train", "signal-switch": "signal-switch:train", "signal-cook": "signal-cook:matched:0",
            "handover": "handover:train", "handover-switch": "handover-switch:train",
            "handover-cook": "handover-cook:matched:0", "hidden_br": "hidden_br:0"}.get(base, base)
    try:
        agent = make_agent(name, layout, seed=3)
    except ArtifactError as exc:  # the trained cooks are not shipped: `mesh run hidden-train` makes them
        pytest.skip(f"not trained here: {exc}")
    assert isinstance(agent, Agent)
    n = 4
    agent.reset(layout, seat, n=n)
    eng = OrderedEngine(layout, seer=layout.order_seer, kinds=layout.order_kinds) if ordered else Engine(layout)
    state = eng.reset(n, seed=5) if ordered else eng.reset(n)
    joint = np.full((n, 2), STAY, np.int64)
    for _ in range(12):
        obs = eng.featurize(state) if seat == layout.order_seer else featurize(layout, state)
        probs = agent.action_probs(state, obs)
        assert probs.shape == (n, N_ACTIONS) and (probs >= 0).all()
        np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-6)
        actions = np.asarray(agent.act(state, obs))
        assert actions.shape == (n,) and ((actions >= 0) & (actions < N_ACTIONS)).all()
        joint[:, seat] = actions
        res = eng.step(state, joint)
        agent.observe(joint.copy(), res)
        beliefs = agent.beliefs()
        assert beliefs is None or (beliefs.shape[0] == n and np.allclose(beliefs.sum(axis=1), 1.0))
