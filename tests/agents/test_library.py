"""The pretrained agent library: loading by name, missing artefacts, the committed models."""

from __future__ import annotations

import numpy as np
import pytest

from mesh.agents.library import load
from mesh.agents.registry import agent_names
from mesh.env.layout import STUDY_LAYOUTS
from mesh.errors import ArtifactError
from mesh.learn import artifacts
from mesh.learn.bc import BCConfig, fit_bc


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
        assert load("bc_all", layout, protocol=protocol, seed=1) is not None
        theta = artifacts.read_manifest(artifacts.artifact_path(protocol, layout, "irl_theta", ".json"))
        for k in theta["theta"]:
            assert artifacts.artifact_path(protocol, layout, f"bc_{k}").is_file()
            assert len(theta["theta"][k]) == 6
