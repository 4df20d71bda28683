"""The pretrained agent library: loading by name, missing artefacts, the committed models."""

from __future__ import annotations

import numpy as np
import pytest

from mesh.agents.bc_agent import BCAgent
from mesh.agents.library import load
from mesh.agents.registry import agent_names
from mesh.env import Engine, featurize
from mesh.env.layout import STUDY_LAYOUTS
from mesh.errors import ArtifactError
from mesh.learn.bc import BCConfig, fit_bc
from mesh.policies import artifacts


def test_names_are_registered():
    names = agent_names()
    for n in ("bc_all", "h_proxy", "h_all", "bc"):
        assert n in names


def test_missing_artefact_is_one_sentence(tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_PRETRAINED", str(tmp_path))
    with pytest.raises(ArtifactError) as err:
        load("bc_all", "forced_coordination")
    assert str(err.value) == ("no pretrained 'bc_all' for layout forced_coordination (protocol train); "
                              "run `mesh train --layout forced_coordination --protocol train`.")
    with pytest.raises(ArtifactError, match=r"no pretrained 'bc_3' .*\(protocol all\); run `mesh train"):
        load("bc:3", "counter_circuit", protocol="all")


def test_loads_from_a_library(tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_PRETRAINED", str(tmp_path))
    rng = np.random.default_rng(0)
    pol, _ = fit_bc(rng.normal(size=(200, 96)).astype(np.float32), rng.integers(0, 6, 200), BCConfig(max_epochs=1))
    pol.save(artifacts.artifact_path("train", "cramped_room", "bc_all"))
    agent = load("bc_all", "cramped_room", seed=0)
    assert agent.name == "bc_all" and agent.policy.weights[0].shape == (64, 96)


@pytest.mark.parametrize("protocol", ["train", "all"])
def test_committed_library_is_complete_and_small(protocol, monkeypatch):
    monkeypatch.delenv("MESH_PRETRAINED", raising=False)
    for layout in STUDY_LAYOUTS:
        for name in ("bc_all", "h_proxy"):
            path = artifacts.artifact_path(protocol, layout, name)
            assert path.is_file(), path
            assert path.stat().st_size < 200_000
            assert artifacts.read_manifest(path.with_suffix(".json"))["config"]["hidden"] == [64, 64]
        agent = load("bc_all", layout, protocol=protocol, seed=1)
        assert isinstance(agent, BCAgent) and agent.name == "bc_all"
        assert agent.policy.weights[0].shape == (64, 96)
        theta = artifacts.read_manifest(artifacts.artifact_path(protocol, layout, "irl_theta", ".json"))
        for k in theta["theta"]:
            assert artifacts.artifact_path(protocol, layout, f"bc_{k}").is_file()
            assert len(theta["theta"][k]) == 6


def _play(agent, layout: str, steps: int = 120, games: int = 8, seed: int = 0):
    """The agent's actions as chef 1 beside a random chef 2, and its action probabilities each step."""
    eng = Engine(layout)
    state = eng.reset(games)
    agent.reset(eng.layout, np.zeros(games, np.int64))
    rng = np.random.default_rng(seed)
    acts, probs = [], []
    for _ in range(steps):
        obs = featurize(eng.layout, state)
        probs.append(agent.action_probs(state, obs))
        a = agent.act(state, obs)
        acts.append(a)
        eng.step(state, np.stack([a, rng.integers(0, 6, games)], axis=1))  # checks the actions are legal
    return np.array(acts), np.array(probs)


@pytest.mark.parametrize("layout", ["cramped_room", "forced_coordination"])
def test_shipped_agents_play_legally_and_replay_with_a_seed(layout, monkeypatch):
    monkeypatch.delenv("MESH_PRETRAINED", raising=False)
    acts, probs = _play(load("bc_all", layout, seed=3), layout)
    assert acts.dtype == np.int64 and acts.min() >= 0 and acts.max() < 6
    np.testing.assert_allclose(probs.sum(axis=2), 1.0, atol=1e-6)
    assert len(np.unique(acts)) >= 4  # a human model moves, it does not stand still
    again, _ = _play(load("bc_all", layout, seed=3), layout)
    np.testing.assert_array_equal(acts, again)  # the same seed plays the same game
    other, _ = _play(load("bc_all", layout, seed=4), layout)
    assert (acts != other).any()
    greedy = load("bc_all", layout, seed=5, greedy=True, unstick=False)
    g_acts, g_probs = _play(greedy, layout)
    np.testing.assert_array_equal(g_acts, g_probs.argmax(axis=2))


def test_names_map_to_their_models(monkeypatch):
    monkeypatch.delenv("MESH_PRETRAINED", raising=False)
    lay = "cramped_room"
    obs = featurize(Engine(lay).layout, Engine(lay).reset(4))[:, 0]
    h_all = load("h_all", lay, protocol="train")  # the `all` protocol's bc_all whatever is asked
    np.testing.assert_array_equal(h_all.policy.probs(obs), load("bc_all", lay, protocol="all").policy.probs(obs))
    assert h_all.name == "h_all"
    train_all = load("bc_all", lay, protocol="train").policy.probs(obs)
    assert not np.allclose(train_all, h_all.policy.probs(obs))  # the protocols' models differ
    assert not np.allclose(load("h_proxy", lay).policy.probs(obs), train_all)
    from mesh.policies.bc import BCPolicy

    direct = BCPolicy.load(artifacts.artifact_path("train", lay, "bc_1"))
    np.testing.assert_array_equal(load("bc:1", lay).policy.probs(obs), direct.probs(obs))
