"""Ground-truth partners and gt-adapt by name: shipped pool, labels, and a study round."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mesh.agents.library import load
from mesh.policies import artifacts

LAYOUT = "cramped_room"


def _shipped(name: str) -> bool:
    return artifacts.artifact_path("train", LAYOUT, name).exists()


pytestmark = pytest.mark.skipif(not _shipped("ground_truth"), reason="no ground-truth pool shipped")


def test_shipped_pool_is_split_by_style_with_every_label_in_every_split():
    doc = json.loads(artifacts.artifact_path("train", LAYOUT, "ground_truth", ".json").read_text())
    by = {s: {(p["name"], p["label"]) for p in doc["partners"] if p["split"] == s} for s in ("train", "validation", "test")}
    assert all({label for _, label in v} == {0, 1} for v in by.values())
    assert not ({n for n, _ in by["train"]} & {n for n, _ in by["test"]})
    weights = {p["name"]: tuple(p["weights"].values()) for p in doc["partners"]}
    assert len(set(weights.values())) == len(weights)  # every style its own utility


def test_partners_by_split_carry_their_labels():
    test = load("gt:test", LAYOUT, seed=1)
    assert test.population.labels == [0, 0, 1, 1, 0, 0, 1, 1]  # the first styles' test partners, then the extra ones
    assert test.population.names[4:] == ["gt:cook6", "gt:cook7", "gt:server6", "gt:server7"]
    one = load("gt:cook4", LAYOUT)
    assert one.population.names == ["gt:cook4"] and one.population.labels == [0]


def test_ground_truth_partner_and_gt_adapt_play_a_study_round():
    from mesh.study.config import load_config
    from mesh.study.game import Game

    agents = ["gt-adapt", "gt:cook4"] if _shipped("gt_generalist") else ["gt:cook4", "baseline"]
    assert load_config(agents=agents).agents == tuple(agents)
    for name in agents:
        sent: list[str] = []
        game = Game(round_id=1, participant_id=1, stage_index=0, stage={"kind": "round"}, layout=LAYOUT, agent=name,
                    agent_index=1, n_steps=5, step_s=0.15, rules="2019", seed=0, send=sent.append)
        for _ in range(5):
            game.tick(0.0)
        assert game.finished and len(game.rows) == 5
        if name == "gt-adapt":
            assert all(len(json.loads(r["beliefs"])) == 2 for r in game.rows)
            assert np.isclose(sum(json.loads(game.rows[-1]["beliefs"])), 1.0)
