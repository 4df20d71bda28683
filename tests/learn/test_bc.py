"""Behaviour cloning: data, training, held-out accuracy vs the majority predictor, model files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mesh.data import load_trials
from mesh.learn.bc import (
    BCConfig,
    BCPolicy,
    action_metrics,
    bc_dataset,
    fit_bc,
    majority_metrics,
    train_bc_models,
)

LAYOUT = "cramped_room"


@pytest.fixture(scope="module")
def splits():
    return load_trials(split="train", layouts=[LAYOUT]), load_trials(split="test", layouts=[LAYOUT])


def test_dataset_has_both_chefs(splits):
    train, _ = splits
    X, y = bc_dataset(train[:1], "keep")
    assert X.shape == (2 * train[0].n_steps, 96) and y.shape == (2 * train[0].n_steps,)
    Xd, yd = bc_dataset(train[:1], "drop")
    assert (yd != 4).all() and len(yd) == int((train[0].actions != 4).sum())


@pytest.mark.parametrize("stay_policy", ["drop", "keep"])
def test_bc_beats_majority_on_heldout(splits, stay_policy):
    train, test = splits
    X, y = bc_dataset(train, stay_policy)
    pol, info = fit_bc(X, y, BCConfig(max_epochs=2, stay_policy=stay_policy))
    assert info.epochs <= 2 and info.n_val == pytest.approx(0.15 * len(y), abs=1)
    Xt, yt = bc_dataset(test, stay_policy)  # held-out teams, scored on the steps the model was made for
    bc, maj = action_metrics(pol, Xt, yt), majority_metrics(y, yt)
    assert bc["nll"] < maj["nll"] - 0.1
    if stay_policy == "drop":
        assert bc["accuracy"] > maj["accuracy"] + 0.2


def test_policy_file_roundtrip_and_size(tmp_path, splits):
    X, y = bc_dataset(splits[0][:2])
    pol, _ = fit_bc(X, y, BCConfig(max_epochs=1))
    path = pol.save(tmp_path / "m.pt")
    assert path.stat().st_size < 200_000
    back = BCPolicy.load(path)
    np.testing.assert_allclose(back.probs(X[:50]), pol.probs(X[:50]), rtol=1e-6)
    assert back.config["hidden"] == [64, 64] or tuple(back.config["hidden"]) == (64, 64)
    p = pol.probs(X[:10])
    np.testing.assert_allclose(p.sum(1), 1.0, rtol=1e-6)


def test_train_bc_models_writes_library(tmp_path):
    cfg = BCConfig(max_epochs=1, eval_games=2)
    res = train_bc_models(LAYOUT, "train", cfg, out_root=tmp_path, names=("bc_all", "h_proxy"),
                          assignments={}, log=lambda *a: None)
    assert set(res) == {"bc_all", "h_proxy"}
    folder = tmp_path / "train" / LAYOUT
    man = json.loads((folder / "bc_all.json").read_text())
    for key in ("command", "seed", "git_commit", "metrics", "config", "created"):
        assert key in man
    assert man["config"]["stay_policy"] == cfg.stay_policy
    assert "bc_bc_soups" in man["metrics"] and "heldout" in man["metrics"]
    assert (folder / "h_proxy.pt").is_file()


def test_finetune_keeps_normalisation(splits):
    X, y = bc_dataset(splits[0][:2])
    base, _ = fit_bc(X, y, BCConfig(max_epochs=1))
    X2, y2 = bc_dataset(splits[0][2:3])
    tuned, info = fit_bc(X2, y2, BCConfig(finetune_max_epochs=1), init=base, finetune=True)
    np.testing.assert_array_equal(tuned.mean, base.mean)
    assert info.epochs == 1


def test_validation_mask_is_fixed_per_trial(splits):
    tr = splits[0][0]
    from mesh.learn.bc import validation_mask

    m = validation_mask(tr, 0.15, 0)
    np.testing.assert_array_equal(m, validation_mask(tr, 0.15, 0))
    assert abs(m.mean() - 0.15) < 0.03
    X, y, v = bc_dataset([tr], "drop", 0.15, 0)
    assert v.shape == y.shape and v.dtype == bool
