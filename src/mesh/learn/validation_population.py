"""A validation partner population carved from the train split (no test-split data at all).

For choosing an adaptive agent's design without looking at the held-out population
(:mod:`mesh.learn.population`), the train teams of a layout are split into ``FOLDS`` leave-teams-out
folds (teams in the population's trial order, team i in fold ``i % FOLDS``). For fold f:

* ``bc_all^f``: BC trained, as the library's ``bc_all`` is, on the train teams *outside* fold f;
* ``bc_<k>^f``: ``bc_all^f`` fine-tuned on the teams of strategy k outside fold f (the fold's own
  human models for a belief; ``bc_all^f`` itself where no such team is left);
* the fold's members: one model per chef of the fold's teams, ``bc_all^f`` fine-tuned on that chef's
  steps with the same config and early stopping as a held-out member;
* the fold's training partners: the same for every chef *outside* the fold (for a policy trained
  against a population of people and validated on the fold's chefs, :mod:`mesh.learn.population_ppo`).

So a fold's chefs are, to every BC model an agent uses on that fold, as unseen as the test-split
chefs are to the library's models. (The library's PPO policies were trained with partners fitted on
all train teams; retraining them per fold is beyond this project's compute, and the bias it gives
is the same for every candidate agent.)

Files go to ``$MESH_CACHE/validation/<layout>/``: ``fold<f>.pt`` (a :class:`Population`),
``fold<f>_partners.pt`` (another), ``fold<f>_bc_all.pt``, ``fold<f>_bc_<k>.pt`` and ``fold<f>.json`` (teams, labels, config); they are rebuilt when the config,
the teams or the strategy assignments change.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

from mesh.agents.library import load_bc_policy
from mesh.data import load_trials
from mesh.learn.bc import BCConfig, bc_dataset, fit_bc
from mesh.learn.population import chef_dataset
from mesh.paths import atomic_write_text, cache_dir
from mesh.policies.bc import BCPolicy
from mesh.policies.population import Population, member_name, trial_order
from mesh.strategy import load_assignments

FOLDS = 2
VERSION = 2  # of the files' contents (part of the cache key)


def validation_dir(layout: str) -> Path:
    return cache_dir() / "validation" / layout


def train_teams(layout: str) -> list:
    """The layout's train-split trials in trial order."""
    trials = [t for t in load_trials(layouts=[layout]) if t.split == "train"]
    return sorted(trials, key=lambda t: trial_order(t.trial_id))


def fold_of(i: int) -> int:
    return i % FOLDS


def _key(layout: str, cfg: BCConfig, teams: list[str], labels: dict[str, int]) -> str:
    blob = json.dumps({"layout": layout, "bc": asdict(cfg), "teams": teams, "labels": labels, "folds": FOLDS,
                       "version": VERSION},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


class ValidationFold:
    """One fold: its chefs (``population``), its human models ``bc_k`` (list by strategy) and labels."""

    def __init__(self, layout: str, fold: int, population: Population, bc_k: list[BCPolicy],
                 labels: dict[str, int], partners: Population | None = None):
        self.partners = partners  # the chefs outside the fold, modelled from the same bc_all^f
        self.layout = layout
        self.fold = fold
        self.population = population
        self.bc_k = bc_k
        self.labels = labels  # team -> strategy of the fold's teams (the train fit's own assignments)

    def member_labels(self) -> list[int | None]:
        return [self.labels.get(t) for t, _ in self.population.members]


def build_folds(layout: str, config: BCConfig | None = None, log=print) -> list[ValidationFold]:
    """The layout's validation folds, from the cache or trained now (a few BC fits per fold)."""
    cfg = config or BCConfig()
    teams = train_teams(layout)
    labels = {str(t): int(s) for t, s in load_assignments(layout, "train").items()}
    k = max(labels.values()) + 1
    folder = validation_dir(layout)
    key = _key(layout, cfg, [t.trial_id for t in teams], labels)
    out = []
    for f in range(FOLDS):
        inside = [t for i, t in enumerate(teams) if fold_of(i) == f]
        outside = [t for i, t in enumerate(teams) if fold_of(i) != f]
        meta_path = folder / f"fold{f}.json"
        if meta_path.exists() and json.loads(meta_path.read_text()).get("key") == key:
            pop = Population.load(folder / f"fold{f}.pt")
            bck = [BCPolicy.load(folder / f"fold{f}_bc_{j}.pt") for j in range(k)]
            out.append(ValidationFold(layout, f, pop, bck, {t.trial_id: labels[t.trial_id] for t in inside},
                                      Population.load(folder / f"fold{f}_partners.pt")))
            continue
        X, y, v = bc_dataset(outside, cfg.stay_policy, cfg.val_frac, cfg.seed)
        base, info = fit_bc(X, y, cfg, val_mask=v)
        log(f"{layout}/validation fold {f}: bc_all on {len(outside)} teams, {info.epochs} epochs, "
            f"val acc {info.val_accuracy:.3f}")
        bck = []
        for j in range(k):
            mine = [t for t in outside if labels.get(t.trial_id) == j]
            if mine:
                X, y, v = bc_dataset(mine, cfg.stay_policy, cfg.val_frac, cfg.seed)
                pol, _ = fit_bc(X, y, cfg, init=base, finetune=True, val_mask=v)
            else:
                log(f"{layout}/validation fold {f}: no team of strategy {j} outside the fold; bc_{j} = bc_all")
                pol = base
            bck.append(pol)
        pop = chef_population(layout, inside, base, cfg)
        partners = chef_population(layout, outside, base, cfg)
        members = pop.members
        folder.mkdir(parents=True, exist_ok=True)
        pop.save(folder / f"fold{f}.pt")
        partners.save(folder / f"fold{f}_partners.pt")
        base.save(folder / f"fold{f}_bc_all.pt")
        for j, pol in enumerate(bck):
            pol.save(folder / f"fold{f}_bc_{j}.pt")
        meta = {"key": key, "layout": layout, "fold": f, "teams": [t.trial_id for t in inside],
                "bc_all_teams": [t.trial_id for t in outside], "members": [member_name(*m) for m in members],
                "labels": {t.trial_id: labels[t.trial_id] for t in inside}, "bc": asdict(cfg)}
        atomic_write_text(meta_path, json.dumps(meta, indent=1))
        out.append(ValidationFold(layout, f, pop, bck, meta["labels"], partners))
    return out


def chef_population(layout: str, trials, base: BCPolicy, config: BCConfig | None = None) -> Population:
    """One model per chef of ``trials``: ``base`` fine-tuned on the chef's steps (as a held-out member)."""
    cfg = config or BCConfig()
    members, policies = [], []
    for tr in trials:
        for player in (0, 1):
            X, y, v = chef_dataset(tr, player, cfg)
            pol, _ = fit_bc(X, y, cfg, init=base, finetune=True, val_mask=v)
            members.append((tr.trial_id, player))
            policies.append(pol)
    return Population.stack(layout, members, policies)


def train_split_chefs(layout: str, config: BCConfig | None = None) -> Population:
    """Every chef of the layout's train split, the library's ``bc_all`` fine-tuned on their steps
    (cached as ``$MESH_CACHE/validation/<layout>/train_chefs.pt``): the training partners of a
    population-trained policy that is shipped."""
    cfg = config or BCConfig()
    path = validation_dir(layout) / "train_chefs.pt"
    base = load_bc_policy("bc_all", layout, "train")
    key = hashlib.sha256(json.dumps({"bc": asdict(cfg), "base": [float(w.sum()) for w in base.weights],
                                     "teams": [t.trial_id for t in train_teams(layout)]},
                                    sort_keys=True).encode()).hexdigest()[:16]
    if path.exists() and path.with_suffix(".key").exists() and path.with_suffix(".key").read_text() == key:
        return Population.load(path)
    pop = chef_population(layout, train_teams(layout), base, cfg)
    path.parent.mkdir(parents=True, exist_ok=True)
    pop.save(path)
    path.with_suffix(".key").write_text(key)
    return pop
