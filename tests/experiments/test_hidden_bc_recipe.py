"""``mesh run hidden-train --recipe bc`` (the paper's recipe on the testbed): θ per found strategy by
MaxEnt IRL on its team games, and a response trained against the strategy's BC model with that reward."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mesh.agents.bc_agent import BCAgent
from mesh.errors import MeshError
from mesh.experiments.hidden import evaluation as ev
from mesh.experiments.hidden import irl
from mesh.experiments.hidden.family import family_of
from mesh.experiments.hidden.models import BC, RECOGNITION
from mesh.experiments.hidden.train import BR, MODELS, _job
from mesh.learn.irl_features import FEATURE_NAMES
from mesh.learn.pipeline import STRATEGY_REWARD
from mesh.policies.bc import BCPolicy

GAMES = 1  # team games per training partner: 40 games, a second or two


def _bc(n_in: int, seed: int) -> BCPolicy:
    """A stand-in BC model (random weights) reading ``n_in`` features."""
    rng = np.random.default_rng(seed)
    sizes = (n_in, 16, 6)
    return BCPolicy([rng.normal(size=(b, a)) for a, b in zip(sizes, sizes[1:], strict=False)],
                    [np.zeros(b) for b in sizes[1:]], np.zeros(n_in), np.ones(n_in))


def _library(root, layout: str) -> dict:
    """A library holding what ``hidden_models`` writes (with the classes as the found strategies, their
    responses named the other way round) and the θ fitted on it; returns the recognition record."""
    fam = family_of(layout)
    games = fam.team_games(layout, "train", GAMES, seed=0)
    folder = root / "train" / layout
    folder.mkdir(parents=True)
    record = {"k": 2, "labels": games.labels.tolist(), "responses": [BR.format(c=1), BR.format(c=0)],
              "partner_cluster": {p: int(c) for p, c in zip(games.partners, games.labels, strict=True)},
              "data": {"split": "train", "games_per_partner": GAMES, "seed": 0}}
    (folder / f"{RECOGNITION}.json").write_text(json.dumps(record))
    for j in range(2):
        _bc(games.obs.shape[1], j).save(folder / f"{BC.format(j=j)}.pt")
    irl.build(layout, root, "test")
    return record


def test_theta_of_a_few_games_is_finite_per_strategy_and_says_where_it_came_from():
    games = family_of("handover_wall").team_games("handover_wall", "train", GAMES, seed=0)
    assert games.features.shape == (len(games.partners), 400, len(FEATURE_NAMES))
    out = irl.fit(games, games.labels, 2)
    assert sorted(out["theta"]) == ["0", "1"]
    for j, theta in out["theta"].items():
        assert len(theta) == len(FEATURE_NAMES) and np.all(np.isfinite(theta)) and np.any(np.asarray(theta) != 0)
        info = out["per_strategy"][j]
        assert info["games"] == np.flatnonzero(games.labels == int(j)).tolist()
        assert info["n_demo_segments"] == 4 * len(info["games"])  # 400 steps in segments of 100
    assert out["n_sample_segments"] == 4 * len(games.partners)


def test_signal_team_features_count_every_served_soup():
    games = family_of("signal_split").team_games("signal_split", "train", GAMES, seed=0)
    served = games.features[:, :, FEATURE_NAMES.index("soup_served")].sum(axis=1)
    assert served.tolist() == [len(s) for s in games.soups] and served.sum() > 0


@pytest.mark.parametrize("layout,seat", [("handover_wall", 0), ("signal_split", None)])
def test_a_bc_response_trains_against_its_strategys_bc_model_with_its_reward(tmp_path, layout, seat):
    _library(tmp_path, layout)
    thetas = irl.load(layout, tmp_path)["theta"]
    folder = tmp_path / "train" / layout
    for c, j in ((0, 1), (1, 0)):  # hidden_br_c answers strategy j (the record's responses)
        job = _job(layout, BR.format(c=c), 50_000, 0, recipe="bc", root=tmp_path)
        assert isinstance(job.partner, BCAgent) and job.partner.name == BC.format(j=j)
        want = BCPolicy.load(folder / f"{BC.format(j=j)}.pt")
        assert all(np.array_equal(a, b) for a, b in zip(job.partner.policy.weights, want.weights, strict=True))
        reward = job.config.reward
        assert reward.kind == "strategy" and reward.theta == thetas[str(j)] and len(reward.theta) == 6
        assert reward.task_reward == STRATEGY_REWARD["task_reward"] and reward.theta_scale == STRATEGY_REWARD["theta_scale"]
        assert reward.shaping_mode == ("shared" if seat is not None else "own")
        assert job.seat == seat and job.init_policy is None and job.config.init_actor == ""
        assert job.config.total_steps == 50_000
    before = _job(layout, BR.format(c=0), 50_000, 0, recipe="bc", root=tmp_path).workdir
    _bc(96 + (layout.startswith("signal_") * 2), 7).save(folder / f"{BC.format(j=1)}.pt")  # another BC model
    assert _job(layout, BR.format(c=0), 50_000, 0, recipe="bc", root=tmp_path).workdir != before


def test_the_bc_recipe_names_the_command_when_models_or_theta_are_missing(tmp_path):
    with pytest.raises(MeshError, match=f"--name {MODELS}") as err:
        _job("handover_wall", BR.format(c=0), 1000, 0, recipe="bc", root=tmp_path)
    assert str(err.value).count(". ") == 0 and str(err.value).endswith(".")
    _library(tmp_path, "handover_wall")
    rec = tmp_path / "train" / "handover_wall" / f"{RECOGNITION}.json"
    rec.write_text(rec.read_text() + " ")  # strategies refitted: θ is no longer theirs
    assert irl.current("handover_wall", tmp_path) is None
    with pytest.raises(MeshError, match="--recipe bc"):
        _job("handover_wall", BR.format(c=0), 1000, 0, recipe="bc", root=tmp_path)


def test_the_evaluation_reads_the_bc_recipe_from_the_manifest(tmp_path):
    folder = tmp_path / "train" / "handover_wall"
    folder.mkdir(parents=True)
    (folder / f"{BR.format(c=0)}.json").write_text(json.dumps({"recipe": "bc", "config": {"reward": {}}}))
    assert ev.recipe_of("handover_wall", tmp_path) == "bc"
