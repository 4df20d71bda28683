"""Why matching gains little on a ground-truth pool: separability, recognisers, cross-play.

``mesh run ground-truth-why --layout L [--games N] --json OUT`` (docs/ground-truth.md, section
"Why"), three small measurements:

* :func:`separability` — how differently the classes play in what the recogniser sees: the
  partner's own and its teammate's subtask counts per game, per class; and the cross-validated
  accuracy of a logistic regression on per-game counts (leave one *partner* out, so it scores
  styles it never saw): an upper bound for any recogniser of those counts;
* :func:`recogniser_variants` — the HMM + K-means recogniser on the team sequence (as
  :func:`mesh.experiments.ground_truth.evaluation.recogniser_ari`) and on the partner's own subtasks, K fixed to
  the number of classes: ARI against the label, against the partner's identity, and the mean
  number of subtasks per cluster; and plain K-means on the partner's own subtask counts, per game
  and on each partner's mean over its games;
* :func:`crossplay` — every response (``gt_br:<k>``, ``gt_generalist``, ``baseline``) with every
  partner of a split, soups per game by partner class; and how often the responses would act
  differently on the same states (argmax disagreement, total variation of their action
  distributions on the states of the generalist's games).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import adjusted_rand_score
from sklearn.model_selection import LeaveOneGroupOut, StratifiedKFold, cross_val_score
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from mesh.agents.library import load
from mesh.data.subtasks import SUBTASKS, annotate
from mesh.env.engine import Engine
from mesh.env.features import N_FEATURES, featurize
from mesh.env.layout import load_layout
from mesh.evaluate import test_ledger
from mesh.experiments import command_line
from mesh.experiments.ground_truth.agents import class_count, pool_agent
from mesh.paths import atomic_write_text
from mesh.rollouts.play import play
from mesh.strategy.clustering import kmeans_labels
from mesh.strategy.recogniser import StrategyRecogniser
from mesh.strategy.sequences import sequences_from_table


def partner_games(layout: str, teammate: str, split: str, n: int, seed: int = 0, train_seed: int = 0
                  ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``n`` games of ``teammate`` with every partner of ``split``, in both seats.

    Returns (games: one row per game with seat, partner, label, soups and the partner's own
    (``own:<subtask>``) and the teammate's (``mate:<subtask>``) subtask counts; events: one row per
    subtask with ``team``, ``t``, ``player`` (0 partner, 1 teammate: the seat is fixed per fit) and
    ``subtask``)."""
    width = len(load_layout(layout).grid[0])
    rows, events = [], []
    for idx in (0, 1):
        agent = load(teammate, layout, seed=seed, train_seed=train_seed)
        partner = pool_agent(layout, split, seed=seed + 1)
        partner.games_per_member = n
        total = n * len(partner.population)
        roll = play(agent, partner, layout, total, seed=seed + 7919 * idx, agent_index=idx)
        for g in range(total):
            team = f"s{idx}g{g:04d}"
            counts = {f"{who}:{s}": 0 for who in ("own", "mate") for s in SUBTASKS}
            for t, p, sub, _w, _x, _y in annotate(roll.codes[:, g], np.zeros_like(roll.codes[:, g]), width):
                who = 1 if p == idx else 0  # 0: the partner, 1: the teammate
                counts[f"{'mate' if who else 'own'}:{sub}"] += 1
                events.append({"team": team, "seat": idx, "t": t, "player": who, "subtask": sub})
            rows.append({"team": team, "seat": idx, "partner_chef": 2 - idx, "member": partner.game_member_names[g],
                         "label": int(partner.game_labels[g]), "soups": int(roll.soups[g]), **counts})
    return pd.DataFrame(rows), pd.DataFrame(events)


def _cv_accuracy(x: np.ndarray, y: np.ndarray, groups: np.ndarray, seed: int) -> dict:
    model = make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000))
    by_partner = cross_val_score(model, x, y, groups=groups, cv=LeaveOneGroupOut())
    shuffled = cross_val_score(model, x, y, cv=StratifiedKFold(5, shuffle=True, random_state=seed))
    return {"leave_one_partner_out": float(by_partner.mean()), "five_fold": float(shuffled.mean())}


def separability(games: pd.DataFrame, seed: int = 0) -> dict:
    """Per-class mean subtask counts (partner's own and teammate's) and the classifiers' CV accuracy
    on per-game counts (own, teammate, both), per seat."""
    own = [c for c in games if c.startswith("own:")]
    mate = [c for c in games if c.startswith("mate:")]
    out = {"class_means": {}, "cv_accuracy": {}, "majority_share": float(games["label"].value_counts(normalize=True).max())}
    for seat, g in games.groupby("seat"):
        key = f"partner chef {2 - int(seat)}"
        out["class_means"][key] = g.groupby("label")[[*own, *mate, "soups"]].mean().round(2).to_dict("index")
        y, groups = g["label"].to_numpy(), g["member"].to_numpy()
        out["cv_accuracy"][key] = {name: _cv_accuracy(g[cols].to_numpy(np.float64), y, groups, seed)
                                   for name, cols in (("own", own), ("teammate", mate), ("team", own + mate))}
    return out


def recogniser_variants(games: pd.DataFrame, events: pd.DataFrame, k: int, seed: int = 0,
                        n_hidden_grid: tuple[int, ...] = (2, 3, 4)) -> dict:
    """The recogniser (K = ``k``) on the team sequence and on the partner's own subtasks, per seat:
    ARI against the label and the partner, and the rank correlation of clusters with game length."""
    out = {}
    for seat, ev in events.groupby("seat"):
        key = f"partner chef {2 - int(seat)}"
        meta = games[games["seat"] == seat].set_index("team")
        out[key] = {}
        for name, table in (("team", ev), ("own", ev[ev["player"] == 0])):
            data = sequences_from_table(table, min_length=2, on_bad_team="skip")
            rec = StrategyRecogniser(n_hidden_grid=n_hidden_grid, k_grid=(k,), random_state=seed, on_identical="one_cluster").fit(data)
            m = meta.loc[rec.teams_]
            lengths = np.asarray(data.lengths, np.float64)
            res = {"games": len(data), "n_hidden": int(rec.n_hidden_),
                   "ari_label": float(adjusted_rand_score(m["label"], rec.labels_)),
                   "ari_partner": float(adjusted_rand_score(m["member"], rec.labels_)),
                   "length_by_cluster": {int(c): float(lengths[rec.labels_ == c].mean()) for c in np.unique(rec.labels_)},
                   "label_by_cluster": {int(c): float(m["label"].to_numpy()[rec.labels_ == c].mean())
                                        for c in np.unique(rec.labels_)},
                   "by_representation": {r: float(adjusted_rand_score(m["label"], sel.labels))
                                         for r, sel in rec.selections_.items()}}
            out[key][name] = res
    for seat, g in games.groupby("seat"):
        own = g[[c for c in g if c.startswith("own:")]].to_numpy(np.float64)
        means = pd.DataFrame(own).groupby(g["member"].to_numpy()).mean()
        labels = g.groupby("member")["label"].first().loc[means.index]
        out[f"partner chef {2 - int(seat)}"]["kmeans_own_counts"] = {
            "per_game": float(adjusted_rand_score(g["label"], kmeans_labels(_z(own), k, seed))),
            "per_partner_mean": float(adjusted_rand_score(labels, kmeans_labels(_z(means.to_numpy()), k, seed)))}
    seats = [s for s in out if s.startswith("partner")]
    out["mean_ari_label"] = {name: float(np.mean([out[s][name]["ari_label"] for s in seats])) for name in ("team", "own")}
    return out


def _z(x: np.ndarray) -> np.ndarray:
    sd = x.std(axis=0)
    return (x - x.mean(axis=0)) / np.where(sd > 0, sd, 1.0)


def crossplay(layout: str, split: str, n: int, train_seed: int = 0, seed: int = 0, noise_floor: bool = True) -> dict:
    """Soups per game of every response with every partner of ``split`` (mean over both seats),
    by partner and by class; and the responses' disagreement on the generalist's states (with
    ``noise_floor``, also against the same policies of the next training seed)."""
    k = class_count(layout)
    names = [*[f"gt_br:{j}" for j in range(k)], "gt_generalist", "baseline"]
    rows = []
    for name in names:
        for idx in (0, 1):
            partner = pool_agent(layout, split, seed=seed + 1)
            partner.games_per_member = n
            total = n * len(partner.population)
            roll = play(load(name, layout, seed=seed, train_seed=train_seed), partner, layout, total,
                        seed=seed + 7919 * idx, agent_index=idx)
            rows += [{"agent": name, "seat": idx, "member": partner.game_member_names[g],
                      "label": int(partner.game_labels[g]), "soups": int(roll.soups[g])} for g in range(total)]
    df = pd.DataFrame(rows)
    by_class = df.groupby(["agent", "label"])["soups"].mean().unstack("label").round(2)
    by_seat = df.groupby(["agent", "seat", "label"])["soups"].mean().unstack("label").round(2)
    return {"split": split, "games_per_partner_per_seat": n, "train_seed": train_seed,
            "by_class": {a: {int(c): float(v) for c, v in r.items()} for a, r in by_class.iterrows()},
            "by_seat": {f"{a} chef {s + 1}": {int(c): float(v) for c, v in r.items()} for (a, s), r in by_seat.iterrows()},
            "by_partner": df.groupby(["agent", "member"])["soups"].mean().round(2).unstack("member").to_dict("index"),
            "disagreement": disagreement(layout, [*names, *[f"{a}@{train_seed + 1}" for a in names[:-1] if noise_floor]],
                                         split, n, train_seed, seed)}


def disagreement(layout: str, names: list[str], split: str, n: int, train_seed: int = 0, seed: int = 0) -> dict:
    """On the states of the generalist's games with ``split``'s partners (both seats): for every
    pair of policies, the fraction of steps where their most likely actions differ and the mean
    total variation between their action distributions. ``name@S`` is the policy of PPO training
    seed S (the same recipe, another seed: the noise floor of the comparison)."""
    lay = load_layout(layout)
    probs: dict[str, list[np.ndarray]] = {a: [] for a in names}
    for idx in (0, 1):
        gen = load("gt_generalist", layout, seed=seed, train_seed=train_seed)
        others = {a: load(a.split("@")[0], layout, seed=seed, train_seed=int(a.split("@")[1]) if "@" in a else train_seed)
                  for a in names}
        partner = pool_agent(layout, split, seed=seed + 1)
        partner.games_per_member = n
        total = n * len(partner.population)
        eng = Engine(lay)
        state = eng.reset(total)
        gen.rng, partner.rng = np.random.default_rng(seed + 7919 * idx), np.random.default_rng(seed + 7919 * idx + 1)
        gen.reset(lay, np.full(total, idx))
        partner.reset(lay, np.full(total, 1 - idx))
        for a in others.values():
            a.reset(lay, np.full(total, idx))
        obs = np.empty((total, 2, N_FEATURES), np.float32)
        joint = np.zeros((total, 2), np.int64)
        for _ in range(400):
            featurize(lay, state, out=obs)
            for a, agent in others.items():
                probs[a].append(agent.action_probs(state, obs))
            joint[:, idx] = gen.act(state, obs)
            joint[:, 1 - idx] = partner.act(state, obs)
            res = eng.step(state, joint, check=False)
            gen.observe(joint, res)
            partner.observe(joint, res)
    stacked = {a: np.concatenate(p) for a, p in probs.items()}
    out = {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            pa, pb = stacked[a], stacked[b]
            out[f"{a} vs {b}"] = {"argmax_differs": float(np.mean(pa.argmax(1) != pb.argmax(1))),
                                  "total_variation": float(0.5 * np.abs(pa - pb).sum(1).mean())}
    return out


@dataclass
class Config:
    """``mesh run ground-truth-why``'s options."""

    layout: str = field(metadata={"help": "the layout"})
    games: int = field(default=10, metadata={"help": "games per partner per seat"})
    split: str = field(default="test", metadata={"help": "the partners' split"})
    teammate: list[str] = field(default_factory=list, metadata={
        "help": "the partners' teammates (default: baseline, gt_generalist)"})
    crossplay_split: list[str] = field(default_factory=list, metadata={
        "help": "splits of the cross-play (default: train, test)"})
    train_seed: int = field(default=0, metadata={"help": "PPO training seed of the responses"})
    noise_floor: bool = field(default=True, metadata={
        "help": "compare with the next training seed's policies (--no-noise-floor: a library without them)"})
    json: Path | None = field(default=None, metadata={"help": "write the measurements as JSON here"})


def main(config: Config) -> int:
    """Separability and recognisers per teammate, cross-play per split; the test partners' use in the ledger."""
    a = config
    k = class_count(a.layout)
    out = {"layout": a.layout, "split": a.split, "games_per_partner_per_seat": a.games, "teammates": {},
           "crossplay": {}}
    mates, crossplay_splits = a.teammate or ["baseline", "gt_generalist"], a.crossplay_split or ["train", "test"]
    for mate in mates:
        games, events = partner_games(a.layout, mate, a.split, a.games, train_seed=a.train_seed)
        out["teammates"][mate] = {"separability": separability(games),
                                  "recogniser": recogniser_variants(games, events, k)}
        print(f"{mate}: {json.dumps(out['teammates'][mate]['separability']['cv_accuracy'])}", flush=True)
        print(f"{mate}: recogniser ARI {out['teammates'][mate]['recogniser']['mean_ari_label']}", flush=True)
    for split in crossplay_splits:
        out["crossplay"][split] = crossplay(a.layout, split, a.games, a.train_seed, noise_floor=a.noise_floor)
        print(f"crossplay {split}: {json.dumps(out['crossplay'][split]['by_class'])}", flush=True)
        print(f"disagreement {split}: {json.dumps(out['crossplay'][split]['disagreement'])}", flush=True)
    if a.json:
        atomic_write_text(a.json, json.dumps(out, indent=1, default=float) + "\n")
    if "test" in (a.split, *crossplay_splits):  # the test partners were played: the ledger lists who played them
        agents = [*(mates if a.split == "test" else []),
                  *([*[f"gt_br:{j}" for j in range(k)], "gt_generalist", "baseline"] if "test" in crossplay_splits else [])]
        test_ledger.record(command_line("ground-truth-why", config),
                           list(dict.fromkeys(agents)), ["gt:test"], [a.layout], {"seed": 0, "train_seed": a.train_seed},
                           a.json, games=a.games, project=True)
    return 0
