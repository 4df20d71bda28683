"""The evaluation harness and the `mesh evaluate` JSON contract."""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

from mesh.cli import app
from mesh.env.agent import RandomAgent, StayAgent
from mesh.evaluate.harness import evaluate
from mesh.rollouts.play import play

KEYS = {"layout", "agent", "partner", "agent_index", "games", "soups_mean", "soups_sd", "reward_mean"}
FLUENCY = {"human_idle_s", "robot_idle_s", "concurrent_s", "functional_delay_s"}


def test_play_shapes_and_soup_count():
    roll = play(RandomAgent(), StayAgent(), "cramped_room", games=6, seed=0, agent_index=1, horizon=50)
    assert roll.actions.shape == (50, 6, 2) and roll.codes.shape == (50, 6, 2)
    assert (roll.actions[:, :, 0] == 4).all()  # the partner is chef 0
    np.testing.assert_allclose(roll.total_reward, 20.0 * roll.soups)


def test_evaluate_summary_keys():
    out = evaluate("random", "stay", "coordination_ring", games=3, seed=1, agent_index=0, horizon=30)
    assert KEYS <= set(out) and out["games"] == 3 and out["soups_mean"] == 0.0
    assert FLUENCY <= set(out) and out["human_idle_s"] == 30 * 0.15  # the stay partner is always idle


def test_cli_json_contract():
    res = CliRunner().invoke(app, ["evaluate", "--agent", "random", "--partner", "random", "--all", "--games", "2",
                                   "--horizon", "20", "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert isinstance(rows, list) and len(rows) == 10
    assert {(r["layout"], r["agent_index"]) for r in rows} == {(r["layout"], i) for r in rows for i in (0, 1)}
    for r in rows:
        assert KEYS <= set(r) and r["games"] == 2 and r["agent"] == "random"


def test_cli_with_library_agent_and_bad_args():
    r = CliRunner().invoke(app, ["evaluate", "--agent", "bc_all", "--partner", "h_proxy", "--layout", "cramped_room",
                                 "--games", "3", "--horizon", "40", "--json"])
    assert r.exit_code == 0, r.output
    assert [row["agent_index"] for row in json.loads(r.stdout)] == [0, 1]
    bad = CliRunner().invoke(app, ["evaluate", "--agent", "random", "--partner", "stay", "--json"])
    assert bad.exit_code != 0
