"""The validation split of the train teams: folds that keep a chef's team out of every model used on it."""

from __future__ import annotations

import numpy as np


def test_folds_are_leave_teams_out_and_never_touch_the_test_split(tmp_path, monkeypatch):
    from mesh.agents.moe import strategy_count
    from mesh.learn.bc import BCConfig
    from mesh.learn.validation_population import build_folds, train_teams

    monkeypatch.setenv("MESH_CACHE", str(tmp_path))
    cfg = BCConfig(max_epochs=2, finetune_max_epochs=1)
    folds = build_folds("forced_coordination", cfg, log=lambda *_: None)
    teams = {t.trial_id for t in train_teams("forced_coordination")}
    inside = [{t for t, _ in f.population.members} for f in folds]
    assert set.union(*inside) == teams and not set.intersection(*inside)  # every train team in one fold
    for f, mine in zip(folds, inside, strict=True):
        assert {t for t, _ in f.partners.members} == teams - mine  # training partners: the other teams
        assert all("-train-" in t for t in mine)
        assert len(f.population) == 2 * len(mine) and len(f.bc_k) == strategy_count("forced_coordination")
    again = build_folds("forced_coordination", cfg, log=lambda *_: None)  # read back from the cache
    assert np.array_equal(again[0].population.weights[0], folds[0].population.weights[0])
