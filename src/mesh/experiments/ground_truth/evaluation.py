"""Validate MESH on partners whose style is known: recogniser, agents, verdicts.

The partners are the ground-truth pool (:mod:`mesh.experiments.ground_truth.pool`).

Per layout, against the pool's test partners (styles no policy trained with), and on validation
partners for the one choice the adaptive agent makes:

* :func:`recogniser_ari`: the HMM + K-means recogniser (the one fitted to people) clusters the
  games of the test partners; adjusted Rand index against their labels;
* :func:`identification`: a belief agent's argmax at 10 s and 30 s against the partner's label
  (accuracy, Cohen's κ, the largest-label share);
* :func:`oracle_gain`: the matched response ``gt_br:<label>`` minus the pool generalist, paired
  by partner;
* :func:`comparisons`: MESH, MESH-Bayes and the adaptive agent against the generalist, the
  baseline and the equal-compute control ``baseline+1M``, paired by partner, Holm over the cells,
  with the spread over training seeds;
* :func:`select` chooses ``gt-adapt``'s rule on the validation partners and writes it.

``mesh run ground-truth-eval --layout L ... --json OUT`` runs them all (and ``--select``
first); :func:`report_lines` makes the report section, every finding sentence from the numbers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.metrics import adjusted_rand_score

from mesh.agents.library import load
from mesh.agents.moe import act_by_rule
from mesh.data.subtasks import annotate
from mesh.env.agent import Agent
from mesh.env.layout import load_layout
from mesh.evaluate import test_ledger
from mesh.evaluate.experiments import STEP_S, paired_population_table
from mesh.evaluate.significance import cohen_kappa, seed_spread, with_holm
from mesh.experiments import command_line
from mesh.experiments.ground_truth.agents import CHOICE, class_count, load_pool, pool_agent
from mesh.paths import atomic_write_text, portable_path, write_or_print
from mesh.rollouts.play import play
from mesh.strategy.clustering import kmeans_labels
from mesh.strategy.recogniser import StrategyRecogniser
from mesh.strategy.sequences import sequences_from_table

ADAPTIVE = ("gt-adapt", "gt-mesh", "gt-mesh-bayes")
REFERENCES = ("gt_generalist", "baseline", "baseline+1M")
BELIEF_AGENTS = ("gt-adapt", "gt-mesh", "gt-mesh-bayes")
CHECKPOINTS_S = (10.0, 30.0)
CANDIDATES = {  # gt-adapt's rules tried on validation partners
    "generalist": {"rule": "commit", "threshold": 1.1},  # never sure enough: the generalist throughout
    "commit-0.6": {"rule": "commit", "threshold": 0.6},
    "commit-0.9": {"rule": "commit", "threshold": 0.9},
    "mix": {"rule": "mix", "threshold": 0.0},
}


def games(agent: Agent, name: str, layout: str, split: str, n: int, seed: int, idx: int,
          train_seed: int, library: Path | None = None) -> tuple[pd.DataFrame, Agent, object]:
    """``n`` games with every partner of ``split`` (agent at chef ``idx``): one row per game with its
    partner (``member``) and label; also the agent and the rollout."""
    partner = pool_agent(layout, split, seed=seed + 1, library=library)
    partner.games_per_member = n
    total = n * len(partner.population)
    roll = play(agent, partner, layout, total, seed=seed + 7919 * idx, agent_index=idx)
    df = pd.DataFrame({"layout": layout, "agent": name, "agent_index": idx, "train_seed": train_seed,
                       "member": partner.game_member_names, "label": partner.game_labels,
                       "game": np.arange(total), "soups": roll.soups.astype(int)})
    return df, agent, roll


def play_named(names: list[str], layout: str, split: str, n: int, train_seeds: tuple[int, ...], seed: int = 0,
               action_rule: str | None = None, library: Path | None = None, **choice) -> pd.DataFrame:
    """Every agent of ``names`` with every partner of ``split``, both chefs, every training seed (the
    output library ``library`` read first)."""
    frames = []
    for name in names:
        for ts in train_seeds:
            for idx in (0, 1):
                kw = choice if name == "gt-adapt" else {}
                agent = load(name, layout, seed=seed, train_seed=ts, action_rule=action_rule, library=library, **kw)
                frames.append(games(agent, name, layout, split, n, seed, idx, ts, library)[0])
    return pd.concat(frames, ignore_index=True)


# ---- the recogniser -------------------------------------------------------------------------------

ONE = "one_cluster"  # games that all look alike to a representation are one cluster (ARI 0), not an error

def recogniser_ari(layout: str, split: str = "test", n: int = 6, agent: str = "baseline", seed: int = 0,
                   n_hidden_grid: tuple[int, ...] = (2, 3, 4), choose: bool = True) -> dict:
    """Cluster the games of ``split``'s partners with the strategy recogniser (``agent`` as the
    other chef, one fit per seat of the partner) and score the clusters against the labels (ARI);
    K free (the recogniser's silhouette choice) and K fixed to the number of classes; per game
    and per partner (each partner's games joined into one sequence, :func:`partner_table`), with
    the per-partner representation chosen on the other partners (``choose``,
    :func:`choose_representation`)."""
    k = class_count(layout)
    out = {"layout": layout, "split": split, "games_per_partner": n, "agent": agent, "seats": []}
    for idx in (0, 1):
        df, table = _subtask_games(layout, agent, split, n, seed, idx)
        data = sequences_from_table(table, min_length=2, on_bad_team="skip")
        truth = {f"g{g:04d}": int(lab) for g, lab in enumerate(df["label"])}
        seat = {"partner_chef": 2 - idx, "games": len(data), "subtask_counts_ari": _counts_ari(table, truth, k, seed),
                "per_partner": _partner_ari(table, df, k, n_hidden_grid, seed)}
        for key, grid in (("k_free", None), ("k_fixed", (k,))):
            rec = StrategyRecogniser(n_hidden_grid=n_hidden_grid, k_grid=grid, random_state=seed, on_identical=ONE).fit(data)
            labels = [truth[t] for t in rec.teams_]
            seat[key] = {"k": int(rec.k_), "ari": float(adjusted_rand_score(labels, rec.labels_)),
                         "representations": {name: float(adjusted_rand_score(labels, sel.labels))
                                             for name, sel in rec.selections_.items()}}
        out["seats"].append(seat)
    out["ari_k_free"] = float(np.mean([s["k_free"]["ari"] for s in out["seats"]]))
    out["subtask_counts_ari"] = float(np.mean([s["subtask_counts_ari"] for s in out["seats"]]))
    out["ari_k_fixed"] = float(np.mean([s["k_fixed"]["ari"] for s in out["seats"]]))
    out["ari_k_fixed_by_representation"] = {
        name: float(np.mean([s["k_fixed"]["representations"][name] for s in out["seats"]]))
        for name in out["seats"][0]["k_fixed"]["representations"]}
    out["per_partner_ari_by_representation"] = {
        name: float(np.mean([s["per_partner"]["k_fixed"][name] for s in out["seats"]]))
        for name in out["seats"][0]["per_partner"]["k_fixed"]}
    out["per_partner_ari_k_free"] = float(np.mean([s["per_partner"]["k_free"] for s in out["seats"]]))
    if choose:
        rep = choose_representation(layout, n, agent, seed, n_hidden_grid, exclude=split)
        out["per_partner_chosen"] = {**rep, "ari": out["per_partner_ari_by_representation"][rep["representation"]]}
    return out


def _subtask_games(layout: str, agent: str, split: str | None, n: int, seed: int, idx: int
                   ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``n`` games of ``agent`` (chef ``idx``) with every partner of ``split``: the games' rows and
    their event table (team ``g<index>``, players by chef)."""
    width = len(load_layout(layout).grid[0])
    df, _, roll = games(load(agent, layout, seed=seed), agent, layout, split, n, seed, idx, 0)
    rows = []
    for g in range(roll.codes.shape[1]):
        for t, p, sub, _where, _x, _y in annotate(roll.codes[:, g], np.zeros_like(roll.codes[:, g]), width):
            rows.append({"team": f"g{g:04d}", "t": t, "player": p, "subtask": sub})
    return df, pd.DataFrame(rows)


def choose_representation(layout: str, n: int = 6, agent: str = "baseline", seed: int = 0,
                          n_hidden_grid: tuple[int, ...] = (2, 3, 4), exclude: str = "test") -> dict:
    """The recogniser's representation for per-partner recognition, chosen on the partners outside
    ``exclude`` (train and validation: the test partners' labels are not looked at): the largest
    mean ARI over both seats with K = the number of classes; ties go to the recogniser's order."""
    k = class_count(layout)
    records, _ = load_pool(layout)
    keep = {f"gt:{r['name']}" for r in records if r["split"] != exclude}
    scores = []
    for idx in (0, 1):
        df, table = _subtask_games(layout, agent, None, n, seed + 1, idx)
        inside = df["member"].isin(keep).to_numpy()
        teams = {f"g{g:04d}" for g in np.flatnonzero(inside)}
        sub = df[inside].reset_index(drop=True)
        renamed = {f"g{g:04d}": f"g{j:04d}" for j, g in enumerate(np.flatnonzero(inside))}
        tab = table[table["team"].isin(teams)]
        tab = tab.assign(team=tab["team"].map(renamed))
        scores.append(_partner_ari(tab, sub, k, n_hidden_grid, seed)["k_fixed"])
    mean = {name: float(np.mean([s[name] for s in scores])) for name in scores[0]}
    best = max(mean.values())
    return {"representation": next(name for name, v in mean.items() if v == best), "chosen_on": sorted(keep),
            "choice_ari": mean}


def partner_table(table: pd.DataFrame, members: dict[str, str], horizon: int = 400) -> pd.DataFrame:
    """The event table with each partner's games joined, in game order, into one sequence whose
    team is the partner: the label belongs to the partner, and one 400-step game carries little of
    it (docs/ground-truth.md, "Why"). ``table``'s teams are ``g<index>`` (the game's index)."""
    game = table["team"].str[1:].astype(int)
    return (table.assign(team=table["team"].map(members), t=game * horizon + table["t"])
            .sort_values(["team", "t", "player"], kind="stable").reset_index(drop=True))


def _partner_ari(table: pd.DataFrame, games_df: pd.DataFrame, k: int, n_hidden_grid, seed: int) -> dict:
    """The recogniser on one sequence per partner (:func:`partner_table`): ARI of each
    representation with K = ``k``, and of the default with K free (silhouette)."""
    members = {f"g{g:04d}": m for g, m in enumerate(games_df["member"])}
    label_of = dict(zip(games_df["member"], games_df["label"].astype(int), strict=False))
    data = sequences_from_table(partner_table(table, members), min_length=2, on_bad_team="skip")
    out = {"partners": len(data)}
    for key, grid in (("k_fixed", (k,)), ("k_free", None)):
        rec = StrategyRecogniser(n_hidden_grid=n_hidden_grid, k_grid=grid, random_state=seed, on_identical=ONE).fit(data)
        labels = [label_of[t] for t in rec.teams_]
        out[key] = ({name: float(adjusted_rand_score(labels, sel.labels)) for name, sel in rec.selections_.items()}
                    if key == "k_fixed" else float(adjusted_rand_score(labels, rec.labels_)))
        if key == "k_free":
            out["k_free_k"] = int(rec.k_)
    return out


def _counts_ari(table: pd.DataFrame, truth: dict[str, int], k: int, seed: int) -> float:
    """ARI of K-means on each game's standardised (player, subtask) counts: a reference that
    shows how much of the label the subtask events carry without the HMM."""
    counts = table.groupby(["team", "player", "subtask"]).size().unstack(["player", "subtask"], fill_value=0)
    counts = counts.reindex(sorted(truth), fill_value=0)
    x = counts.to_numpy(np.float64)
    x = (x - x.mean(axis=0)) / np.where(x.std(axis=0) > 0, x.std(axis=0), 1.0)
    return float(adjusted_rand_score([truth[t] for t in counts.index], kmeans_labels(x, k, seed)))


# ---- identification -------------------------------------------------------------------------------

def identification(layout: str, agent: str = "gt-adapt", split: str = "test", n: int = 6,
                   train_seeds: tuple[int, ...] = (0,), seed: int = 0) -> dict:
    """The belief's argmax at each of :data:`CHECKPOINTS_S` against the partner's label."""
    k = class_count(layout)
    steps = [int(round(c / STEP_S)) for c in CHECKPOINTS_S]
    confusion = {c: np.zeros((k, k), int) for c in CHECKPOINTS_S}
    for ts in train_seeds:
        for idx in (0, 1):
            df, moe, _ = games(load(agent, layout, seed=seed, train_seed=ts), agent, layout, split, n, seed, idx, ts)
            guess = moe.belief_trace().argmax(axis=2)
            for c, s in zip(CHECKPOINTS_S, steps, strict=True):
                np.add.at(confusion[c], (df["label"].to_numpy(), guess[s]), 1)
    first = next(iter(confusion.values()))
    share = float(first.sum(axis=1).max() / max(1, first.sum()))
    return {"layout": layout, "agent": agent, "split": split, "k": k, "largest_label_share": share,
            "confusion": {f"{c:g}s": m.tolist() for c, m in confusion.items()},
            "accuracy": {f"{c:g}s": float(np.trace(m) / max(1, m.sum())) for c, m in confusion.items()},
            "kappa": {f"{c:g}s": cohen_kappa(m) for c, m in confusion.items()}}


# ---- does the adaptive agent adapt? ----------------------------------------------------------------

class _Watched(Agent):
    """An :class:`~mesh.agents.adaptive.AdaptiveAgent` that plays exactly as itself (the same
    distributions and random draws) and records, every step, each policy's weight in its action
    distribution and whether its most likely action differs from its generalist's."""

    def __init__(self, inner) -> None:
        super().__init__()
        self.inner = inner
        self.name = inner.name
        self.weights: list[np.ndarray] = []
        self.differs: list[np.ndarray] = []

    def reset(self, layout, index, n: int | None = None) -> None:
        super().reset(layout, index, n)
        self.inner.reset(layout, index, n)
        self.weights, self.differs = [], []

    def act(self, state, obs) -> np.ndarray:
        self.weights.append(self.inner.policy_weights())
        probs = self.inner.action_probs(state, obs)
        general = self.inner.policies[0].action_probs(state, obs)
        self.differs.append(probs.argmax(axis=1) != general.argmax(axis=1))
        return act_by_rule(probs, self.inner.action_rule, self.rng)

    def observe(self, joint_actions, result) -> None:
        self.inner.observe(joint_actions, result)


def adaptation(layout: str, split: str = "test", n: int = 6, train_seeds: tuple[int, ...] = (0,),
               seed: int = 0) -> dict:
    """Whether ``gt-adapt``'s play changes with the partner: per seat and partner class, the share
    of steps each of its policies (the generalist, ``gt_br:<k>``) chose the action, and the share of
    steps where its most likely action differs from the generalist's — over the same games as
    :func:`identification` and the comparisons (same seeds)."""
    k = class_count(layout)
    policies = ["gt_generalist", *[f"gt_br:{j}" for j in range(k)]]
    rows = []
    for ts in train_seeds:
        for idx in (0, 1):
            watched = _Watched(load("gt-adapt", layout, seed=seed, train_seed=ts))
            df, _, _ = games(watched, "gt-adapt", layout, split, n, seed, idx, ts)
            share = np.stack(watched.weights).mean(axis=0)  # (N, K + 1)
            differs = np.stack(watched.differs).mean(axis=0)
            for g, label in enumerate(df["label"]):
                rows.append({"train_seed": ts, "agent_index": idx, "label": int(label), "differs": float(differs[g]),
                             **{p: float(share[g, j]) for j, p in enumerate(policies)}})
    frame = pd.DataFrame(rows)
    cells = frame.groupby(["agent_index", "label"])[["differs", *policies]].mean().round(4).reset_index()
    return {"layout": layout, "split": split, "policies": policies, "games": len(frame),
            "cells": cells.to_dict("records"), "differs": float(frame["differs"].mean())}


# ---- oracle gain and comparisons ------------------------------------------------------------------

def oracle_gain(frame: pd.DataFrame, generalist: str = "gt_generalist") -> pd.DataFrame:
    """Per cell: the matched response (``gt_br:<label>`` of each partner) paired with the generalist."""
    matched = frame[frame["agent"] == "gt_br:" + frame["label"].astype(str)].assign(agent="matched")
    both = pd.concat([matched, frame[frame["agent"] == generalist]], ignore_index=True)
    return with_holm(paired_population_table(both, "matched", generalist))


def comparisons(frame: pd.DataFrame, agents=ADAPTIVE, references=REFERENCES) -> dict[str, pd.DataFrame]:
    """``"<a> vs <b>"``: the paired table (Holm over its cells) with the seed spread beside it."""
    out = {}
    for a in agents:
        for b in references:
            if a not in set(frame["agent"]) or b not in set(frame["agent"]):
                continue
            tab = with_holm(paired_population_table(frame, a, b))
            spread = seed_spread(frame, a, b)
            if not spread.empty:
                tab = tab.merge(spread[["layout", "agent_index", "seed_min", "seed_max", "seed_diffs"]],
                                on=["layout", "agent_index"], how="left")
            out[f"{a} vs {b}"] = tab
    return out


def select(layout: str, n: int = 6, train_seeds: tuple[int, ...] = (0,), seed: int = 0,
           write: Path | None = None) -> dict:
    """gt-adapt's rule chosen on the validation partners: of the :data:`CANDIDATES` whose paired
    difference from the generalist alone is ≥ 0 in both seats, the one with the largest sum."""
    frames = [play_named(["gt-adapt"], layout, "validation", n, train_seeds, seed, **conf).assign(agent=name)
              for name, conf in CANDIDATES.items()]
    frame = pd.concat(frames, ignore_index=True)
    scores = {}
    for name in CANDIDATES:
        if name == "generalist":
            continue
        tab = paired_population_table(frame, name, "generalist")
        scores[name] = {"diff": [float(d) for d in tab["diff"]], "sum": float(tab["diff"].sum())}
    admissible = {c: s for c, s in scores.items() if min(s["diff"]) >= 0}
    chosen = max(admissible, key=lambda c: admissible[c]["sum"]) if admissible else "generalist"
    choice = {**CANDIDATES[chosen], "gamma": 0.99, "name": chosen}
    doc = {"layout": layout, "split": "validation", "games_per_partner": n, "train_seeds": list(train_seeds),
           "candidates": scores, "choice": choice,
           "means": frame.groupby(["agent", "agent_index"])["soups"].mean().round(3).reset_index().to_dict("records")}
    if write is not None:
        path = Path(write) / "train" / layout / f"{CHOICE}.json"
        atomic_write_text(path, json.dumps(doc, indent=1) + "\n")
        doc["written"] = portable_path(path)
    return doc


def evaluate_layout(layout: str, n: int = 6, train_seeds: tuple[int, ...] = (0,), seed: int = 0,
                    ari_games: int = 6) -> dict:
    """Everything of the module doc for one layout (test partners)."""
    k = class_count(layout)
    names = [*ADAPTIVE, *REFERENCES, *[f"gt_br:{j}" for j in range(k)]]
    frame = play_named(names, layout, "test", n, train_seeds, seed)
    return {"layout": layout, "games_per_partner": n, "train_seeds": list(train_seeds),
            "partners": sorted(set(frame["member"])),
            "recogniser": recogniser_ari(layout, "test", ari_games, seed=seed),
            "identification": {a: identification(layout, a, "test", n, train_seeds, seed) for a in BELIEF_AGENTS},
            "adaptation": adaptation(layout, "test", n, train_seeds, seed),
            "oracle_gain": oracle_gain(frame).to_dict("records"),
            "comparisons": {key: t.to_dict("records") for key, t in comparisons(frame).items()},
            "means": frame.groupby(["agent", "agent_index"])["soups"].mean().round(3).reset_index().to_dict("records")}


def holm_across_layouts(results: list[dict], alpha: float = 0.05) -> list[dict]:
    """``results`` (of :func:`evaluate_layout`, one per layout) with every comparison's Holm
    correction, and the oracle gain's, taken over the cells of *all* the layouts together (each
    layout alone corrects over its two seats only); in place, and returned."""
    tables: dict[str, list[dict]] = {}
    for r in results:
        tables.setdefault("oracle gain", []).extend(r.get("oracle_gain", []))
        for key, rows in r.get("comparisons", {}).items():
            tables.setdefault(key, []).extend(rows)
    for rows in tables.values():
        if rows:
            corrected = with_holm(pd.DataFrame([{"diff": row["diff"], "p": row["p"]} for row in rows]), alpha)
            for row, p, v in zip(rows, corrected["p_holm"], corrected["verdict_holm"], strict=True):
                row["p_holm"], row["verdict_holm"] = float(p), v
    for r in results:
        r["holm_over"] = [x["layout"] for x in results]
    return results


def evaluated_agents(results: list[dict]) -> list[str]:
    """Every agent that played the test partners in ``results`` (of :func:`evaluate_layout`), first seen first."""
    names = [m["agent"] for r in results for m in r["means"]]
    names += [r["recogniser"]["agent"] for r in results if r["recogniser"].get("agent")]
    return list(dict.fromkeys(names))


# ---- the report section -----------------------------------------------------------------------------

def _cell(r: dict) -> str:
    return f"{r['layout']} (chef {int(r['agent_index']) + 1})"


def _verdicts(rows: list[dict]) -> tuple[dict, dict]:
    raw = {v: [_cell(r) for r in rows if r["verdict"] == v] for v in ("wins", "ties", "loses")}
    holm = {v: [_cell(r) for r in rows if r["verdict_holm"] == v] for v in ("wins", "ties", "loses")}
    return raw, holm


def comparison_table(rows: list[dict], a: str, b: str) -> list[str]:
    """Markdown rows of one paired comparison with both verdicts and the seed spread."""
    lines = [f"| cell | partners | {a} | {b} | diff | 95% CI | p | verdict | Holm p | Holm verdict | per seed |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        seeds = ", ".join(f"{d:+.2f}" for d in r.get("seed_diffs") or [])
        lines.append(f"| {_cell(r)} | {r['members']} | {r[f'{a}_mean']:.2f} | {r[f'{b}_mean']:.2f} | {r['diff']:+.2f} "
                     f"| [{r['ci_low']:+.2f}, {r['ci_high']:+.2f}] | {r['p']:.3g} | {r['verdict']} | {r['p_holm']:.3g} "
                     f"| {r['verdict_holm']} | {seeds} |")
    return lines


def adaptation_lines(results: list[dict]) -> list[str]:
    """The table of which policy ``gt-adapt`` played with each class, and how often its choice changed
    its most likely action (results without an ``adaptation`` entry are left out)."""
    have = [r for r in results if r.get("adaptation")]
    if not have:
        return []
    lines = ["### Does gt-adapt adapt?", "",
             "Share of steps on which each policy chose `gt-adapt`'s action (its rule's weight), and of steps where "
             "its most likely action differs from its generalist's, per seat and test partner class:", "",
             "| cell | partner class | " + " | ".join(have[0]["adaptation"]["policies"]) + " | action differs |",
             "|---|---|" + "---|" * len(have[0]["adaptation"]["policies"]) + "---|"]
    for r in have:
        for c in r["adaptation"]["cells"]:
            lines.append(f"| {_cell({'layout': r['layout'], 'agent_index': c['agent_index']})} | {c['label']} | "
                         + " | ".join(f"{c[p]:.2f}" for p in r["adaptation"]["policies"]) + f" | {c['differs']:.2f} |")
    lines += ["", "`gt-adapt`'s most likely action differs from the generalist's on "
              + ", ".join(f"{r['adaptation']['differs']:.0%} of steps in {r['layout']}" for r in have) + ".", ""]
    return lines


def report_lines(results: list[dict]) -> list[str]:
    """The ground-truth section: recogniser, identification, oracle gain, comparisons."""
    lay_names = ", ".join(r["layout"] for r in results)
    seeds = results[0]["train_seeds"] if results else []
    lines = ["## Ground truth: partners whose strategy is known", "",
             f"Layouts: {lay_names}. Partners from `mesh run ground-truth` (hidden utilities over "
             "event features, docs/ground-truth.md), test split only (styles no policy trained with); "
             f"{results[0]['games_per_partner'] if results else 0} games per partner per chef and PPO training seed "
             f"{seeds}. Verdicts: paired t-test over partners, uncorrected and Holm-corrected over the cells of each "
             "comparison" + (f" in all {len(results)} layouts together ({2 * len(results)} cells)"
                             if results and results[0].get("holm_over") else " within its layout") + ".", "",
             "| layout | recogniser ARI (K free) | ARI (K = classes) | ARI by representation (K = classes) | "
             "subtask counts + K-means | per partner: ARI (representation chosen on train + validation partners) | "
             + " | ".join(f"{a} acc 10 s / 30 s | κ 10 s / 30 s" for a in BELIEF_AGENTS) + " | largest label share |",
             "|---|---|---|---|---|---|" + "---|---|" * len(BELIEF_AGENTS) + "---|"]
    for r in results:
        ident = r["identification"]
        reps = ", ".join(f"{n} {v:.2f}" for n, v in r["recogniser"]["ari_k_fixed_by_representation"].items())
        chosen = r["recogniser"].get("per_partner_chosen")
        per_partner = f"{chosen['ari']:.2f} ({chosen['representation']})" if chosen else "-"
        lines.append(f"| {r['layout']} | {r['recogniser']['ari_k_free']:.2f} | {r['recogniser']['ari_k_fixed']:.2f} | "
                     f"{reps} | {r['recogniser']['subtask_counts_ari']:.2f} | {per_partner} | "
                     + " | ".join(f"{ident[a]['accuracy']['10s']:.2f} / {ident[a]['accuracy']['30s']:.2f} | "
                                  f"{ident[a]['kappa']['10s']:.2f} / {ident[a]['kappa']['30s']:.2f}"
                                  for a in BELIEF_AGENTS)
                     + f" | {ident[BELIEF_AGENTS[0]]['largest_label_share']:.2f} |")
    ident30 = {a: [r["identification"][a]["accuracy"]["30s"] for r in results] for a in BELIEF_AGENTS}
    kappa30 = {a: [r["identification"][a]["kappa"]["30s"] for r in results] for a in BELIEF_AGENTS}
    aris = [r["recogniser"]["ari_k_fixed"] for r in results]
    counts = [r["recogniser"]["subtask_counts_ari"] for r in results]
    lines += ["", f"The recogniser's ARI with K set to the number of classes is {min(aris):.2f}–{max(aris):.2f} "
              f"({sum(a >= 0.9 for a in aris)} of {len(aris)} layouts reach 0.9; K-means on plain subtask counts "
              f"{min(counts):.2f}–{max(counts):.2f}). At 30 s "
              + "; ".join(f"`{a}` names the partner's class in {np.mean(ident30[a]):.0%} of games (κ "
                          f"{np.mean(kappa30[a]):.2f}; ≥ 90 % in {sum(x >= 0.9 for x in ident30[a])} of {len(results)} "
                          "layouts)" for a in BELIEF_AGENTS) + ".", ""]
    per = [r["recogniser"]["per_partner_chosen"]["ari"] for r in results if r["recogniser"].get("per_partner_chosen")]
    if per:
        lines += [f"With each partner's games joined into one sequence (the label belongs to the partner, not to "
                  f"one game) the recogniser's ARI is {min(per):.2f}–{max(per):.2f} ({sum(a >= 0.9 for a in per)} of "
                  f"{len(per)} layouts reach 0.9).", ""]
    lines += adaptation_lines(results)
    gain_rows = [row for r in results for row in r["oracle_gain"]]
    lines += ["### Oracle gain: the matched response over the pool generalist", "",
              *comparison_table(gain_rows, "matched", "gt_generalist"), ""]
    big = [_cell(g) for g in gain_rows if g["diff"] >= 1.0]
    lines += [f"The matched response serves at least one soup per game more than the generalist in {len(big)} of "
              f"{len(gain_rows)} cells" + (f" ({', '.join(big)})" if big else "") + "; Holm-significant gains: "
              f"{sum(g['verdict_holm'] == 'wins' for g in gain_rows)}, losses: "
              f"{sum(g['verdict_holm'] == 'loses' for g in gain_rows)}.", ""]
    keys = list(results[0]["comparisons"]) if results else []
    lines += ["### The adaptive agents against the generalist, the baseline and the equal-compute control", ""]
    summary = ["| comparison | cells | wins | ties | loses | Holm wins | Holm loses | mean diff |",
               "|---|---|---|---|---|---|---|---|"]
    for key in keys:
        rows = [row for r in results for row in r["comparisons"][key]]
        a, b = key.split(" vs ")
        raw, holm = _verdicts(rows)
        summary.append(f"| {key} | {len(rows)} | {len(raw['wins'])} | {len(raw['ties'])} | {len(raw['loses'])} | "
                       f"{len(holm['wins'])} | {len(holm['loses'])} | {np.mean([x['diff'] for x in rows]):+.2f} |")
    lines += summary + [""]
    for key in keys:
        rows = [row for r in results for row in r["comparisons"][key]]
        a, b = key.split(" vs ")
        raw, holm = _verdicts(rows)
        lines += [f"#### {a} versus {b}", "", *comparison_table(rows, a, b), "",
                  f"`{a}` serves more soups than `{b}` in {len(raw['wins'])} of {len(rows)} cells uncorrected and "
                  f"{len(holm['wins'])} after Holm" + (f" ({', '.join(holm['wins'])})" if holm["wins"] else "")
                  + f"; fewer in {len(raw['loses'])} uncorrected and {len(holm['loses'])} after Holm"
                  + (f" ({', '.join(holm['loses'])})" if holm["loses"] else "") + ".", ""]
    return lines


@dataclass
class Config:
    """``mesh run ground-truth-eval``'s options."""

    layout: list[str] = field(metadata={"help": "layouts (repeat the option for more)"})
    games: int = field(default=6, metadata={"help": "games per partner per chef and training seed"})
    train_seed: list[int] = field(default_factory=list, metadata={"help": "PPO training seeds (default 0)"})
    select: bool = field(default=False, metadata={"help": "choose gt-adapt's rule on validation partners first"})
    write: Path | None = field(default=None, metadata={"help": "with --select: library root to write gt_adapt.json into"})
    json: Path | None = field(default=None, metadata={"help": "write the results as JSON here"})
    md: Path | None = field(default=None, metadata={"help": "write the report section here (default: print it)"})


def main(config: Config) -> int:
    """Select (with ``select``), evaluate every layout, Holm across layouts, record the test
    partners' use in the ledger, and write the JSON and the report."""
    a = config
    seeds = tuple(a.train_seed or [0])
    out = {"selection": {}, "results": []}
    for layout in a.layout:
        if a.select:
            out["selection"][layout] = select(layout, a.games, seeds, write=a.write)
            print(f"{layout}: gt-adapt chose {out['selection'][layout]['choice']['name']} on validation", flush=True)
        out["results"].append(evaluate_layout(layout, a.games, seeds))
        print(f"{layout}: evaluated", flush=True)
    holm_across_layouts(out["results"])
    test_ledger.record(command_line("ground-truth-eval", config),
                       evaluated_agents(out["results"]), ["gt:test"], a.layout, {"seed": 0, "train_seeds": list(seeds)},
                       [r for r in (a.json, a.md) if r is not None], games=a.games, project=True)
    if a.json:
        atomic_write_text(a.json, json.dumps(out, indent=1, default=float) + "\n")
    text = "\n".join(report_lines(out["results"])) + "\n"
    write_or_print(text, a.md)
    return 0


