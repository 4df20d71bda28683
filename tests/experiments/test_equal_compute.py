"""The equal-compute control baseline+1M: popgen's exact recipe with the baseline's own partner."""

from __future__ import annotations

import json

import pytest

from mesh.agents.ppo_agent import CONTROL, CONTROL_FILE
from mesh.cli import main as mesh_main
from mesh.env.layout import STUDY_LAYOUTS
from mesh.experiments import ConfigError, popgen
from mesh.experiments.popgen import recipe_overrides
from mesh.learn import population_ppo as pp
from mesh.policies import artifacts


def test_control_and_popgen_are_trained_by_one_call_with_the_same_steps_and_seeds(monkeypatch, tmp_path):
    """`mesh run popgen --control` and `mesh run popgen` run train_popgen with the same steps and seeds; only
    the partners differ (bc_all alone against the train-split chefs)."""
    calls = []

    def fake_train(layout, partners, steps, seed, workdir, log=print, name=pp.NAME, overrides=None):
        calls.append((name, layout, steps, seed, partners.names, overrides, workdir.name))
        return {"config": json.dumps(pp.finetune_config(steps, seed, overrides).to_dict())}, {}

    monkeypatch.setattr(popgen, "train_popgen", fake_train)
    monkeypatch.setattr(popgen, "save_popgen", lambda *a, **k: tmp_path / "x.pt")
    monkeypatch.setattr(popgen, "train_split_chefs",
                        lambda layout: pp.bc_all_partner(layout).__class__.stack(
                            layout, [("t0", 0), ("t0", 1)], [artifacts_bc(layout)] * 2))
    args = ["run", "popgen", "--layout", "cramped_room", "--seed", "0", "--seed", "2", "--out", str(tmp_path)]
    for argv in ([*args, "--control"], args):
        with pytest.raises(SystemExit) as exc:
            mesh_main(argv)
        assert exc.value.code == 0
    control, chefs = calls[:2], calls[2:]
    assert [(c[2], c[3]) for c in control] == [(c[2], c[3]) for c in chefs] == [(1_000_000, 0), (1_000_000, 2)]
    assert {c[0] for c in control} == {CONTROL} and control[0][4] == ["bc_all:0"]
    assert len(chefs[0][4]) == 2
    assert all(c[5] == {} for c in calls)
    # the control of an experiment's recipe: the same overrides as the responses', its own work folder
    assert popgen.main(popgen.Config(layout=["cramped_room"], out=tmp_path, seed=[0, 2], control=True,
                                     response_config=["n_envs=32"])) == 0
    assert [c[5] for c in calls[4:]] == [{"n_envs": 32}] * 2 and calls[4][6].endswith("-n_envs32")


def artifacts_bc(layout):
    from mesh.agents.library import load_bc_policy

    return load_bc_policy("bc_all", layout, "train")


def test_control_refuses_other_step_counts(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        mesh_main(["run", "popgen", "--control", "--layout", "cramped_room", "--steps", "500000", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert capsys.readouterr().err.startswith("error: baseline+1M is trained with 1000000 steps")


@pytest.mark.parametrize("layout", STUDY_LAYOUTS)
def test_shipped_controls_match_popgens_recipe(layout):
    """Every shipped control has popgen's PPO config (steps, seed, hyperparameters) for its seed,
    started from the same baseline, with bc_all as its partner."""
    found = 0
    for seed in (0, 1, 2):
        ctl = artifacts.artifact_path("train", layout, artifacts.seeded_name(CONTROL_FILE, seed), ".json")
        pop = artifacts.artifact_path("train", layout, artifacts.seeded_name(pp.NAME, seed), ".json")
        if not (ctl.exists() and pop.exists()):
            continue
        c, p = json.loads(ctl.read_text()), json.loads(pop.read_text())
        assert c["config"] == p["config"] and c["config"]["seed"] == seed
        assert c["config"]["total_steps"] == pp.CONTROL_STEPS
        assert c["metrics"]["env_steps"] == p["metrics"]["env_steps"]  # whole rollouts: 1,024,000
        assert c["partner"] == "bc_all" and c["start"] == p["start"] == "baseline"
        found += 1
    if not found:
        pytest.skip(f"no control shipped for {layout}")


def test_response_recipe_overrides_change_only_the_named_fields():
    """The shipped recipe is the one without overrides; `--response-config KEY=VALUE` replaces a field
    and refuses a field it must not touch."""
    plain, changed = pp.finetune_config(1000, 3), pp.finetune_config(1000, 3, {"n_envs": 32})
    assert plain.n_envs == 128 and changed.n_envs == 32
    assert {k: v for k, v in changed.to_dict().items() if k != "n_envs"} == \
        {k: v for k, v in plain.to_dict().items() if k != "n_envs"}
    assert recipe_overrides(["n_envs=32", "learning_rate=1e-3"]) == {"n_envs": 32, "learning_rate": 0.001}
    for bad in (["total_steps=5"], ["n_envs"], ["nonsense=1"]):
        with pytest.raises(ConfigError):
            recipe_overrides(bad)
