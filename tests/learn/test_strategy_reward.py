"""The strategy policies' reward: θ_kᵀφ rescaled, optionally on top of the task's soup value."""

from __future__ import annotations

import numpy as np

from mesh.env.events import EV_PICKUP_DISH_DISPENSER, EV_SERVE_SOUP, Events
from mesh.learn.jobs import keyed_config as _keyed
from mesh.learn.pipeline import PipelineConfig
from mesh.learn.shaping import RewardConfig, TrainingReward


def _events(codes):
    ev = Events.empty(len(codes))
    ev.code[:] = np.array(codes, np.int8)
    return ev


def test_task_reward_keeps_cooking_worth_it_when_theta_punishes_dishes():
    theta = [0.0, 0.0, -1.0, 0.0, 0.0, 0.5]  # dish pick-up negative, serving positive
    sparse = np.array([0.0, 20.0], np.float32)
    ev = _events([[EV_PICKUP_DISH_DISPENSER, 0], [EV_SERVE_SOUP, 0]])
    learner = np.zeros(2, np.int64)
    pure = TrainingReward(RewardConfig(kind="strategy", theta=theta, shaping_horizon=0))
    r = pure(sparse, ev, learner, 0)
    assert np.allclose(r, [-20.0, 10.0])  # largest |weight| -> 20
    task = TrainingReward(RewardConfig(kind="strategy", theta=theta, shaping_horizon=0, task_reward=True,
                                       theta_scale=5.0))
    r = task(sparse, ev, learner, 0)
    assert np.allclose(r, [-5.0, 22.5])  # a soup (one dish, one serve) is now worth 17.5 > 0


def test_later_reward_fields_at_their_defaults_leave_job_keys_unchanged():
    from dataclasses import asdict

    later = ("task_reward", "theta_scale", "utility", "pots")  # fields added after the first library
    old = {k: v for k, v in asdict(RewardConfig()).items() if k not in later}
    conf_old = {"ppo": {"lr": 1, "reward": old}}
    conf_new = {"ppo": {"lr": 1, "reward": asdict(RewardConfig())}}
    assert _keyed(conf_new) == conf_old
    conf_strategy = {"ppo": {"lr": 1, "reward": asdict(RewardConfig(task_reward=True, theta_scale=5.0))}}
    assert _keyed(conf_strategy) != conf_old
    assert PipelineConfig(layouts=["cramped_room"]).protocol == "train"
