"""Fitting the held-out partner population: every (test-split trial, player) of a layout is a member,
the train protocol's ``bc_all`` fine-tuned on that chef's own (state, action) steps. What a member is,
its validation steps and the stacked file (``<layout>/population.pt`` and ``.json``):
:mod:`mesh.policies.population`.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import asdict

import numpy as np

from mesh.agents.library import load_bc_policy
from mesh.data import load_trials
from mesh.env.state import STAY
from mesh.errors import MeshError
from mesh.learn.bc import BCConfig, action_metrics, fit_bc, trial_features, validation_mask
from mesh.policies import artifacts
from mesh.policies.bc import BCPolicy
from mesh.policies.population import NAME, PROTOCOL, Population, member_name, trial_order


def heldout_trials(layout: str) -> list:
    """The layout's test-split trials, in member order."""
    trials = [t for t in load_trials(layouts=[layout]) if t.split == "test"]
    return sorted(trials, key=lambda t: trial_order(t.trial_id))


def chef_dataset(trial, player: int, config: BCConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One chef's samples (X (M, 96) float32, y (M,) int64, validation mask (M,)) under the BC
    config's STAY policy and validation split."""
    f = trial_features(trial)
    a = trial.actions[:, player].astype(np.int64)
    keep = np.ones(len(a), bool) if config.stay_policy == "keep" else a != STAY
    vm = validation_mask(trial, config.val_frac, config.seed)[:, player]
    return f[keep, player].astype(np.float32), a[keep], vm[keep]


def bc_all_fingerprint(layout: str, library: artifacts.Library = None) -> str | None:
    """The id of the train library's current ``bc_all`` (the pipeline's artefact fingerprint), read from
    the output library ``library`` first."""
    return artifacts.fingerprint(layout, PROTOCOL, "bc_all", library)


def population_config(layout: str, config: BCConfig, trial_ids: list[str] | None = None,
                      library: artifacts.Library = None) -> dict:
    """What a layout's population is made from (the manifest's ``config``; the pipeline keys on it):
    the BC config, ``bc_all``'s fingerprint and the test-split trial ids."""
    ids = trial_ids if trial_ids is not None else [t.trial_id for t in heldout_trials(layout)]
    return json.loads(json.dumps({"bc": asdict(config), "bc_all": bc_all_fingerprint(layout, library), "trials": list(ids)}))


def train_population(layout: str, config: BCConfig | None = None, base: BCPolicy | None = None,
                     command: str | None = None, log=print, library: artifacts.Library = None) -> dict:
    """Fine-tune, save and describe a layout's population; returns the manifest's metrics.

    ``base`` defaults to the train library's ``bc_all`` of the layout; the population goes to the output
    library ``library`` (None: the default one), which is also read first. Every member is fitted with
    the same config (and seed); its validation steps are its own column of the per-trial
    validation mask, on which ``bc_all`` is scored too.
    """
    cfg = config or BCConfig()
    base = base if base is not None else load_bc_policy("bc_all", layout, PROTOCOL, library)
    trials = heldout_trials(layout)
    if not trials:
        raise MeshError(f"layout {layout} has no test-split trials to make a population from.")
    members, policies, rows = [], [], []
    for tr in trials:
        for player in (0, 1):
            X, y, v = chef_dataset(tr, player, cfg)
            pol, info = fit_bc(X, y, cfg, init=base, finetune=True, val_mask=v)
            Xv, yv = X[v], y[v]
            mine, theirs = action_metrics(pol, Xv, yv), action_metrics(base, Xv, yv)
            members.append((tr.trial_id, player))
            policies.append(pol)
            rows.append({"member": member_name(tr.trial_id, player), "trial_id": tr.trial_id, "player": player,
                         "n_train": info.n_train, "n_val": info.n_val, "epochs": info.epochs,
                         "best_epoch": info.best_epoch, "seconds": round(info.seconds, 2), "seed": cfg.seed,
                         "val_loss": mine["nll"], "val_accuracy": mine["accuracy"],
                         "bc_all_val_loss": theirs["nll"], "bc_all_val_accuracy": theirs["accuracy"]})
            log(f"{layout}/population/{member_name(tr.trial_id, player)}: {info.n_train}+{info.n_val} steps, "
                f"best epoch {info.best_epoch}, val acc {mine['accuracy']:.3f} (bc_all {theirs['accuracy']:.3f})")
    pop = Population.stack(layout, members, policies)
    metrics = {"n_members": len(rows), "summary": summary(rows), "members": rows}
    folder = artifacts.artifact_dir(PROTOCOL, layout, library)
    pop.save(folder / f"{NAME}.pt")
    conf = population_config(layout, cfg, [t.trial_id for t in trials], library)
    artifacts.write_manifest(folder / f"{NAME}.json", command or f"mesh train --layout {layout} --protocol train "
                             "--stage bc", cfg.seed, metrics, conf, kind="population", layout=layout,
                             protocol=PROTOCOL, name=NAME, members=pop.names, bc_all=conf["bc_all"])
    return metrics


def summary(rows: list[dict]) -> dict:
    """Medians over members of the validation accuracy and loss, the member's and bc_all's."""
    def med(key: str) -> float:
        return float(statistics.median(r[key] for r in rows))

    return {"median_val_accuracy": med("val_accuracy"), "median_bc_all_val_accuracy": med("bc_all_val_accuracy"),
            "median_val_loss": med("val_loss"), "median_bc_all_val_loss": med("bc_all_val_loss"),
            "improved": sum(r["best_epoch"] > 0 for r in rows)}
