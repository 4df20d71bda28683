"""Watched games (mesh.rollouts.watch) are the games ``mesh evaluate`` plays, with every state, MESH's own
belief and the policy it acted with recorded; their pictures (mesh.rollouts.watch_render,
mesh.rollouts.belief_figure) mark the robot and show the belief beside the kitchen."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from mesh.env.layout import load_layout
from mesh.evaluate.harness import evaluate
from mesh.rollouts.belief_figure import write_belief_png
from mesh.rollouts.watch import watch
from mesh.rollouts.watch_render import BAR_TOP, ROBOT, frame, write_frame, write_gif

LAYOUT = "asymmetric_advantages"
HORIZON = 60


@pytest.fixture(scope="module")
def mesh_games():
    return watch("gt-adapt", "gt:test", LAYOUT, horizon=HORIZON, strategies=["cook", "server"], classes=["cook", "server"])


def test_watched_games_are_the_games_mesh_evaluate_plays(mesh_games):
    w = mesh_games
    row = evaluate("gt-adapt", "gt:test", LAYOUT, games=1, horizon=HORIZON)
    by_member = {m["trial_id"]: m["soups_mean"] for m in row["per_partner"]}
    assert {name: float(s) for name, s in zip(w.members, w.rollout.soups, strict=True)} == by_member
    assert w.games == 8 and w.steps == HORIZON and len(w.states) == HORIZON + 1
    assert np.array_equal(w.soups[-1], w.rollout.soups)  # the soups so far end at the game's soups
    assert sorted(set(w.labels)) == [0, 1] and w.partner_title(0) == f"{w.members[0]} (cook)"


def test_the_recorded_belief_is_the_agents_own_and_picks_the_partners_class(mesh_games):
    w = mesh_games
    b = w.beliefs
    assert b.shape == (HORIZON + 1, 8, 2)
    assert np.allclose(b[0], 0.5) and np.allclose(b.sum(axis=2), 1.0)
    # gt-adapt names every test partner's class within the first seconds (docs/ground-truth.md)
    assert list(b[-1].argmax(axis=1)) == w.labels
    # it commits to the believed class's response: gt_br:<label> once sure
    assert w.policy_names == ["gt_generalist", "gt_br:0", "gt_br:1"]
    assert [w.policy_names[c] for c in w.chosen[-1]] == [f"gt_br:{k}" for k in w.labels]


def test_an_agent_without_a_belief_is_watched_too():
    w = watch("baseline", "gt:cook4", LAYOUT, horizon=10)
    assert w.beliefs is None and w.chosen is None and w.members == ["gt:cook4"]


def test_the_frame_marks_the_robot_and_sets_the_belief_panel_beside_the_kitchen(mesh_games, tmp_path):
    w, scale = mesh_games, 30
    lay = load_layout(LAYOUT)
    img = np.asarray(frame(w, 2, HORIZON, scale=scale))
    assert img.shape[0] == lay.height * scale and img.shape[1] >= lay.width * scale + 4 * scale
    x, y = lay.xy(int(w.states[HORIZON].pos[2, w.agent_index]))
    cell = img[y * scale : (y + 1) * scale, x * scale : (x + 1) * scale]
    assert (cell == ROBOT).all(axis=2).sum() > scale  # the ring and tag on the robot's cell
    panel = img[:, lay.width * scale :]
    assert (panel == BAR_TOP).all(axis=2).sum() > 20 * scale  # the likeliest class's bar, nearly full
    other = img[:, : lay.width * scale].copy()
    other[y * scale : (y + 1) * scale, x * scale : (x + 1) * scale] = 0
    assert not (other == ROBOT).all(axis=2).any()  # no other cell is marked

    png = write_frame(w, 2, 30, tmp_path / "frame.png", scale=scale)
    assert Image.open(png).size[0] == img.shape[1]
    gif = Image.open(write_gif(w, 2, tmp_path / "game.gif", scale=scale, stride=10))
    assert gif.n_frames == HORIZON // 10 + 1 and gif.size[0] == img.shape[1]
    fig = Image.open(write_belief_png([w], tmp_path / "belief.png"))
    assert fig.size[0] > 300 and fig.size[1] > 300


def test_the_hidden_order_testbed_is_watched_with_the_cooks_belief_and_the_hidden_orders():
    w = watch("signal-cook:adaptive", "signal:test", "signal_split", horizon=150,
              strategies=["left-onion", "left-tomato"], classes=["left-onion", "left-tomato"])
    assert w.games == 10 and sorted(set(w.labels)) == [0, 1] and w.members[0].startswith("left-onion-test")
    row = evaluate("signal-cook:adaptive", "signal:test", "signal_split", games=1, horizon=150)
    assert {m["trial_id"]: m["soups_mean"] for m in row["per_partner"]} == \
        {name: float(s) for name, s in zip(w.members, w.rollout.soups, strict=True)}
    assert np.array_equal(w.soups[-1], w.rollout.soups)  # ordered soups only, as the evaluation counts
    b = w.beliefs
    assert b.shape == (151, 10, 2) and np.allclose(b[0], 0.5)
    assert list(b[-1].argmax(axis=1)) == w.labels  # the convention learned from the soups served
    assert {w.order(g, t) for g in range(10) for t in (0, 75, 150)} <= {"onion", "tomato"}
    coin = watch("signal-cook:coin", "signal:left-onion-test0", "signal_split", horizon=20, belief=False)
    assert coin.beliefs is None and coin.members == ["left-onion-test0"] and coin.labels == [0]
