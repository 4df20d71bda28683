"""The held-out partner population: shipped members, the batched partner, names, per-member scores,
and the population job's caching."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mesh.agents.bc_agent import BCAgent
from mesh.agents.library import load, load_bc_policy
from mesh.agents.members import PopulationAgent
from mesh.env.engine import Engine
from mesh.env.features import featurize
from mesh.env.layout import STUDY_LAYOUTS, load_layout
from mesh.errors import ArtifactError, MeshError
from mesh.evaluate.population import holdout_strategies, per_partner
from mesh.learn.bc import BCConfig, action_metrics
from mesh.learn.population import chef_dataset, heldout_trials
from mesh.policies import artifacts
from mesh.policies.bc import BCPolicy
from mesh.policies.population import Population, load_population, member_name, order_members


@pytest.fixture
def shipped(monkeypatch):
    monkeypatch.delenv("MESH_PRETRAINED", raising=False)


def _manifest(layout: str) -> dict:
    return artifacts.read_manifest(artifacts.artifact_path("train", layout, "population", ".json"))


def test_shipped_population_has_one_small_member_per_test_split_chef(shipped):
    for layout in STUDY_LAYOUTS:
        pop = load_population(layout)
        trials = heldout_trials(layout)
        assert pop.members == order_members((t.trial_id, p) for t in trials for p in (0, 1))
        assert len(pop) == 2 * len(trials)
        man = _manifest(layout)
        assert [m["member"] for m in man["metrics"]["members"]] == pop.names == man["members"]
        assert man["config"]["trials"] == [t.trial_id for t in trials]
        assert artifacts.artifact_path("train", layout, "population").stat().st_size < 1_000_000
    assert load_population("cramped_room").names[:3] == ["cramped_room-test-2:0", "cramped_room-test-2:1",
                                                         "cramped_room-test-13:0"]


def test_shipped_members_fit_their_own_heldout_steps_at_least_as_well_as_bc_all(shipped):
    layout = "cramped_room"
    pop, base, man = load_population(layout), load_bc_policy("bc_all", layout, "train"), _manifest(layout)
    conf = dict(man["config"]["bc"])
    conf["hidden"] = tuple(conf["hidden"])
    cfg = BCConfig(**conf)
    by_id = {t.trial_id: t for t in heldout_trials(layout)}
    improved = 0
    for i, row in enumerate(man["metrics"]["members"]):
        X, y, v = chef_dataset(by_id[row["trial_id"]], row["player"], cfg)
        assert (int(v.sum()), int((~v).sum())) == (row["n_val"], row["n_train"])
        mine, theirs = action_metrics(pop.member_policy(i), X[v], y[v]), action_metrics(base, X[v], y[v])
        assert mine["nll"] <= theirs["nll"] + 1e-6
        assert mine["nll"] == pytest.approx(row["val_loss"], abs=1e-5)
        assert theirs["nll"] == pytest.approx(row["bc_all_val_loss"], abs=1e-5)
        improved += mine["nll"] < theirs["nll"] - 1e-4
    assert improved >= len(pop) // 2  # fine-tuning is not a no-op


def _observations(layout_name: str, n: int, steps: int = 30, seed: int = 0):
    lay = load_layout(layout_name)
    eng = Engine(lay)
    state = eng.reset(n)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        eng.step(state, rng.integers(0, 6, (n, 2)), check=False)
    return lay, state, featurize(lay, state)


def test_population_partner_plays_member_i_over_games_and_matches_each_member_agent(shipped):
    pop = load_population("forced_coordination")
    m = len(pop)
    agent = load("h_population", "forced_coordination", seed=3, games_per_member=4)
    assert isinstance(agent, PopulationAgent) and agent.members == pop.names
    lay, state, obs = _observations("forced_coordination", 4 * m)
    agent.reset(lay, np.full(4 * m, 1))
    assert agent.game_members.tolist() == [i // 4 for i in range(4 * m)]
    assert agent.game_member_names[4] == pop.names[1]
    probs = agent.action_probs(state, obs)
    for i, name in enumerate(pop.names):
        chef = load(f"h_chef:{name}", "forced_coordination", seed=0)
        games = np.flatnonzero(agent.game_members == i)
        chef.reset(lay, np.full(len(games), 1))
        mine = chef.action_probs(None, obs[games])  # a BC agent's probabilities depend on its rows only
        np.testing.assert_allclose(probs[games], mine, atol=1e-6, rtol=0)
    acts = agent.act(state, obs)
    assert acts.shape == (4 * m,) and acts.min() >= 0 and acts.max() < 6
    # default: the games are shared out in equal blocks; more games than blocks wrap around the members
    auto = PopulationAgent(pop, seed=0)
    auto.reset(lay, np.full(2 * m, 0))
    assert auto.game_members.tolist() == [i // 2 for i in range(2 * m)]
    wrap = PopulationAgent(pop, seed=0, games_per_member=1)
    wrap.reset(lay, np.full(m + 2, 0))
    assert wrap.game_members.tolist() == list(range(m)) + [0, 1]


def test_batched_logits_equal_each_members_network_for_any_assignment():
    rng = np.random.default_rng(0)
    shapes = [(8, 5), (8, 8), (6, 8)]
    pols = [BCPolicy([rng.normal(0, 0.3, s) for s in shapes], [rng.normal(0, 0.1, s[0]) for s in shapes],
                     rng.normal(0, 1, 5), rng.uniform(0.5, 2, 5)) for _ in range(3)]
    for p in pols[1:]:
        p.mean, p.std = pols[0].mean, pols[0].std
    pop = Population.stack("toy", [("t-1", 0), ("t-1", 1), ("t-2", 0)], pols)
    obs = rng.integers(0, 2, (11, 5)).astype(np.float32)
    member = rng.integers(0, 3, 11)
    got = pop.probs(obs, member)
    want = np.stack([pols[member[n]].probs(obs[n : n + 1])[0] for n in range(11)])
    np.testing.assert_allclose(got, want, atol=1e-6, rtol=0)


def test_h_chef_names_and_their_errors(shipped):
    chef = load("h_chef:cramped_room-test-13:1", "cramped_room", seed=0)
    assert isinstance(chef, BCAgent) and chef.name == "h_chef:cramped_room-test-13:1"
    pop = load_population("cramped_room")
    i = pop.index(member_name("cramped_room-test-13", 1))
    np.testing.assert_array_equal(chef.policy.weights[0], pop.weights[0][i])
    for bad in ("h_chef:cramped_room-test-99:0", "h_chef:cramped_room-test-13:2", "h_chef:cramped_room-test-13"):
        with pytest.raises(MeshError) as info:
            load(bad, "cramped_room")
        msg = str(info.value)
        assert "h_chef:<trial_id>:<player>" in msg and "cramped_room-test-23" in msg and "\n" not in msg
    with pytest.raises(MeshError, match="needs a member"):
        load("h_chef", "cramped_room")


def test_missing_population_names_the_command(tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_PRETRAINED", str(tmp_path))
    with pytest.raises(ArtifactError, match="mesh train --layout cramped_room --protocol train --stage bc"):
        load("h_population", "cramped_room")


def test_per_partner_counts_and_means():
    rows = per_partner(np.array([1, 3, 2, 2, 5, 0]), np.array([0, 0, 2, 2, 2, 0]), [("a-1", 0), ("a-1", 1), ("a-2", 0)],
                       {"a-1": 1})
    assert [(r["member"], r["games"], r["soups_mean"], r["strategy"]) for r in rows] == [
        ("a-1:0", 3, 4 / 3, 1), ("a-1:1", 0, None, 1), ("a-2:0", 3, 3.0, None)]
    with pytest.raises(ValueError):
        per_partner(np.zeros(3), np.zeros(2, int), [("a", 0)])


def test_evaluate_against_the_population_splits_games_by_member(shipped):
    from mesh.evaluate.harness import evaluate

    layout = "forced_coordination"
    out = evaluate("bc_all", "h_population", layout, games=2, seed=0, agent_index=0, fluency=False)
    pop, strat = load_population(layout), holdout_strategies(layout)
    rows = out["per_partner"]
    assert [r["member"] for r in rows] == pop.names and out["games"] == 2 * len(pop)
    assert all(r["games"] == 2 for r in rows) and out["games_per_partner"] == 2
    assert np.mean([r["soups_mean"] for r in rows]) == pytest.approx(out["soups_mean"])
    assert [r["strategy"] for r in rows] == [strat.get(t) for t, _ in pop.members]
    assert rows[0]["strategy"] is not None and "forced_coordination-test-12" not in strat  # a team never placed
    assert {r["strategy"] for r in rows if r["trial_id"] == "forced_coordination-test-12"} == {None}
    again = evaluate("bc_all", "h_population", layout, games=2, seed=0, agent_index=0, fluency=False)
    assert again["per_partner"] == rows  # fixed seeds: the same games


# ---- the pipeline job ------------------------------------------------------------------------------

def _fake_bc_all(layout: str, created: str) -> None:
    rng = np.random.default_rng(0)
    shapes = [(64, 96), (64, 64), (6, 64)]
    pol = BCPolicy([rng.normal(0, 0.1, s) for s in shapes], [np.zeros(s[0]) for s in shapes], np.zeros(96),
                   np.ones(96), {"hidden": [64, 64]})
    folder = artifacts.artifact_dir("train", layout)
    pol.save(folder / "bc_all.pt")
    artifacts.write_manifest(folder / "bc_all.json", "test", 0, {}, {"hidden": [64, 64]}, kind="bc")
    doc = json.loads((folder / "bc_all.json").read_text())
    doc["created"] = created
    (folder / "bc_all.json").write_text(json.dumps(doc))


def test_population_job_is_cached_and_keyed_by_bc_all(tmp_path, monkeypatch):
    from mesh.data.trials import _store_path, load_trials
    from mesh.learn.jobs import _stamp_path, is_done
    from mesh.learn.pipeline import PipelineConfig, population_job
    from mesh.learn.runners import run_job

    load_trials()  # imported into the cache if it is not there yet
    store = _store_path()
    monkeypatch.setenv("MESH_PRETRAINED", str(tmp_path / "lib"))
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    (tmp_path / "cache").mkdir()
    (tmp_path / "cache" / store.name).symlink_to(store)  # the trials, not the training stamps
    layout = "forced_coordination"
    _fake_bc_all(layout, "2026-01-01T00:00:00Z")
    cfg = PipelineConfig(layouts=[layout], stages=("bc",), bc={"finetune_max_epochs": 1})
    assert population_job(PipelineConfig(layouts=[layout], protocol="all"), layout) is None
    job = population_job(cfg, layout)
    assert not is_done(job)
    first = run_job(job)
    assert not first["skipped"] and artifacts.artifact_path("train", layout, "population").is_file()
    assert run_job(population_job(cfg, layout))["skipped"]
    _stamp_path(job).unlink()  # a fresh cache: the library's manifest still says it is done
    assert is_done(population_job(cfg, layout))
    assert population_job(PipelineConfig(layouts=[layout], stages=("bc",), bc={"finetune_max_epochs": 2}),
                          layout).key != job.key
    _fake_bc_all(layout, "2026-02-02T00:00:00Z")  # bc_all retrained
    moved = population_job(cfg, layout)
    assert moved.key != job.key and not is_done(moved)

