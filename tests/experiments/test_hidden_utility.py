"""Hidden utilities: a chef's own event features, styles by class, and the partner reward."""

from __future__ import annotations

import numpy as np
import pytest

from mesh.env import events as ev
from mesh.env.events import Events
from mesh.env.layout import load_layout
from mesh.errors import MeshError
from mesh.experiments.ground_truth.pool import SPLIT_SIZES, pool_styles, split_of
from mesh.experiments.ground_truth.utility import (
    CLASSES,
    FEATURE_NAMES,
    chef_features,
    draw_styles,
    pot_cells,
)
from mesh.learn.shaping import RewardConfig, TrainingReward

F = {n: i for i, n in enumerate(FEATURE_NAMES)}


def test_features_say_what_each_chef_did_and_where():
    pots = pot_cells(load_layout("asymmetric_advantages"))
    assert len(pots) == 2
    code = np.array([[ev.EV_PICKUP_ONION_DISPENSER, ev.EV_POT_ONION], [ev.EV_PLACE_DISH_COUNTER, ev.EV_POT_ONION]])
    cell = np.array([[-1, pots[0]], [5, pots[1]]])
    flags = np.array([[0, ev.F_POT_WAS_EMPTY], [0, 0]], np.uint8)
    f = chef_features(code, flags, cell, pots)
    assert f.shape == (2, 2, len(FEATURE_NAMES))
    assert f[0, 0, F["onion_pickup"]] == 1 and f[0, 0].sum() == 1
    assert f[0, 1, F["onion_in_empty_pot"]] == 1 and f[0, 1, F["pot_first"]] == 1 and f[0, 1, F["pot_second"]] == 0
    assert f[1, 1, F["onion_in_partial_pot"]] == 1 and f[1, 1, F["pot_second"]] == 1
    assert f[1, 0, F["place_counter"]] == 1 and f[1, 0].sum() == 1


def test_styles_keep_their_class_signs_and_differ_in_weights():
    styles = draw_styles(4, seed=1)
    assert len(styles) == 4 * len(CLASSES)
    for st in styles:
        for feat, sign in CLASSES[st.klass].items():
            assert np.sign(st.weights[F[feat]]) == sign
    cooks = np.array([s.weights for s in styles if s.klass == "cook"])
    assert len({tuple(w) for w in cooks}) == 4
    assert draw_styles(4, seed=1) == styles  # reproducible


def test_split_by_style_holds_every_label_in_every_split():
    styles = pool_styles()
    for split in ("train", "validation", "test"):
        assert {s["label"] for s in styles if s["split"] == split} == set(range(len(CLASSES)))
    assert [split_of(i) for i in range(sum(SPLIT_SIZES))] == ["train"] * 3 + ["validation"] + ["test"] * 2
    names = {split: {s["name"] for s in styles if s["split"] == split} for split in ("train", "test")}
    assert not names["train"] & names["test"]
    # the extra test styles come after the first ones, which keep their places (and so their seeds)
    assert styles[:12] == pool_styles(extra_test=0)
    assert [s["name"] for s in styles[12:]] == ["cook6", "cook7", "server6", "server7"]
    assert {s["split"] for s in styles[12:]} == {"test"} and len(names["test"]) == 8
    assert len({tuple(s["weights"].values()) for s in styles}) == len(styles)


def test_partner_reward_is_its_own_utility_plus_the_soups():
    w = np.zeros(len(FEATURE_NAMES))
    w[F["dish_pickup"]] = 4.0
    w[F["onion_pickup"]] = -2.0
    reward = TrainingReward(RewardConfig(kind="hidden_utility", utility=w.tolist(), shaping_horizon=0.0))
    e = Events.empty(2)
    e.code[:] = [[ev.EV_PICKUP_DISH_DISPENSER, ev.EV_PICKUP_ONION_DISPENSER]] * 2
    out = reward(np.array([20.0, 0.0]), e, np.array([0, 1]), 0)
    assert out.tolist() == [24.0, -2.0]  # game 0: the learner (chef 0) took a dish and a soup was served


def test_partner_reward_needs_every_weight():
    with pytest.raises(MeshError, match="hidden utility"):
        RewardConfig(kind="hidden_utility", utility=[1.0, 2.0]).validate()


def test_other_rewards_keep_their_config_and_job_keys():
    """The hidden-utility fields appear only where set: the shipped library's PPO jobs stay done."""
    from mesh.learn.jobs import is_done
    from mesh.learn.pipeline import PipelineConfig, ppo_jobs
    from mesh.learn.ppo import PPOConfig

    assert not {"utility", "pots"} & set(PPOConfig().to_dict()["reward"])
    hu = PPOConfig(reward=RewardConfig(kind="hidden_utility", utility=[1.0] * len(FEATURE_NAMES), pots=[2]))
    assert PPOConfig.from_dict(hu.to_dict()).reward.utility == [1.0] * len(FEATURE_NAMES)
    cfg = PipelineConfig(layouts=["cramped_room"], protocol="train", ppo_seeds=[0])
    assert all(is_done(j) for j in ppo_jobs(cfg, "cramped_room"))


def test_stronger_aversions_keep_the_styles_and_only_scale_the_avoided_events():
    """``avoid`` maps the same draws onto a larger range: liked and free weights are unchanged, every
    avoided weight lies in the new range, in the same order as before."""
    base, pure = draw_styles(3, seed=2), draw_styles(3, seed=2, avoid=(10.0, 16.0))
    for a, b in zip(base, pure, strict=True):
        for feat, sign in CLASSES[a.klass].items():
            wa, wb = a.weights[F[feat]], b.weights[F[feat]]
            if sign > 0:
                assert wa == wb
            else:
                assert -16.0 <= wb <= -10.0 and wb == pytest.approx(-(10 + (-wa - 3) / 5 * 6), abs=2e-3)
        assert [a.weights[F[f]] for f in ("place_counter", "pot_first")] == [b.weights[F[f]] for f in ("place_counter", "pot_first")]


def test_no_style_can_farm_its_utility():
    """Likes are goal events only, and dropping an item and taking it back always costs: no
    fetching from a dispenser is ever liked, and the two counter weights add up to at most -COUNTER_MARGIN."""
    from mesh.experiments.ground_truth.utility import COUNTER_MARGIN, avoid_range

    pickups = ("onion_pickup", "dish_pickup", "dish_dispenser")
    for avoid in (None, avoid_range("cramped_room"), avoid_range("forced_coordination")):
        for st in draw_styles(6, seed=21, avoid=avoid):
            w = dict(zip(FEATURE_NAMES, st.weights, strict=True))
            assert all(w[f] <= 0 for f in pickups), st
            assert w["place_counter"] + w["pickup_counter"] <= -COUNTER_MARGIN + 1e-3, st
    assert avoid_range("cramped_room") == (10.0, 16.0) and avoid_range("forced_coordination") == (3.0, 8.0)
