"""Choosing MESH-adapt's configuration on a validation split of the train teams (never the test split).

``python -m mesh.evaluate.select_adaptive [--layout L ...] [--games G] [--write DIR] [--json PATH]``

For every layout, on the validation folds of :mod:`mesh.learn.validation_population` (chefs of
train teams, modelled from a ``bc_all`` that never saw their team):

1. every library policy (``baseline`` = policy 0, ``strategy:<j>`` = policy 1 + j) plays every
   validation chef, ``G`` games per chef per position and PPO training seed: the per-chef table
   ``S[position][member][policy]`` and the per-chef oracle (the best policy of each chef, which no
   agent can know in advance: the headroom);
2. the belief (the discounted posterior over the fold's own ``bc_<k>`` human models, γ = 0.99) is
   recorded while the baseline plays (the agent with every response 0 *is* the baseline): the share
   ``q[member][k]`` of a chef's games believed to be strategy k at 30 s;
3. a response table is fitted on one fold and scored on the other (cross-fitting):
   ``response[i][k]`` = the policy with the most soups over the chefs believed k, weighted by q,
   if that beats the baseline, else the baseline;
4. every candidate configuration plays the other fold's chefs with the response fitted that way;
   its score is the paired (same chef, same seeds) difference from the baseline per position.

The chosen candidate of a layout is the one whose smaller paired difference over the two positions
is largest; a candidate must beat the baseline's 0 to be chosen (else the layout plays the
generalist). Its response table is then refitted on both folds and written to
``<DIR>/train/<layout>/adaptive.json`` (``--write``), where ``mesh-adapt`` reads it.
Reference agents (``mesh``, ``mesh-bayes``) are scored too, with the fold's own human models.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

from mesh.agents.adaptive import CHOICE_FILE, AdaptiveAgent
from mesh.agents.bc_agent import BCAgent
from mesh.agents.population_agent import PopulationAgent
from mesh.env.layout import load_layout
from mesh.evaluate.harness import play

LAYOUTS = ("cramped_room", "asymmetric_advantages", "coordination_ring", "forced_coordination", "counter_circuit")
GAMMA = 0.99
CHECK_STEP = 200  # 30 s of play at 0.15 s per step
# The candidates: (name, rule, threshold, response kind); "static" maps every strategy to one policy.
CANDIDATES = (
    ("static", "commit", 0.0, "static"),
    ("commit-0.6", "commit", 0.6, "belief"),
    ("commit-0.9", "commit", 0.9, "belief"),
    ("mix", "mix", 0.0, "belief"),
)


def _policies(layout, k: int, train_seed: int):
    from mesh.agents.registry import make_agent

    return [make_agent("baseline", layout, train_seed=train_seed)] + [
        make_agent(f"strategy:{j}", layout, train_seed=train_seed) for j in range(k)]


def _adaptive(layout, fold, k: int, train_seed: int, response, rule="commit", threshold=0.9) -> AdaptiveAgent:
    humans = [BCAgent(p) for p in fold.bc_k]
    return AdaptiveAgent(_policies(layout, k, train_seed), humans, response, gamma=GAMMA, threshold=threshold,
                         rule=rule)


def play_fold(agent, fold, layout, games: int, idx: int, seed: int = 0):
    """``agent`` with every chef of ``fold`` (``games`` each) at position ``idx``: (soups (M, G), agent)."""
    partner = PopulationAgent(fold.population, games_per_member=games)
    m = len(fold.population)
    roll = play(agent, partner, layout, games * m, seed=seed + 7919 * idx, agent_index=idx)
    return roll.soups.reshape(m, games).astype(float)


def _k(layout: str) -> int:
    from mesh.agents.moe import strategy_count

    return strategy_count(layout, "train")


def fit_response(S: np.ndarray, q: np.ndarray, kind: str) -> np.ndarray:
    """Response table (2, K) from per-chef soups S (2, M, P) and belief shares q (2, M, K)."""
    k = q.shape[2]
    out = np.zeros((2, k), np.int64)
    for i in range(2):
        if kind == "static":
            mean = S[i].mean(axis=0)
            out[i] = int(mean.argmax()) if mean.max() > mean[0] else 0
            continue
        for j in range(k):
            wts = q[i, :, j]
            if wts.sum() <= 0:
                continue
            v = (wts[:, None] * S[i]).sum(axis=0) / wts.sum()
            out[i, j] = int(v.argmax()) if v.max() > v[0] else 0
    return out


def paired(d: np.ndarray) -> dict:
    """Mean, 95% t interval and paired-test p of per-chef differences d."""
    n = len(d)
    mean, se = float(d.mean()), float(d.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0
    half = float(stats.t.ppf(0.975, n - 1) * se) if se > 0 else 0.0
    p = float(stats.ttest_1samp(d, 0.0).pvalue) if se > 0 else (1.0 if mean == 0 else 0.0)
    return {"diff": round(mean, 4), "ci_low": round(mean - half, 4), "ci_high": round(mean + half, 4),
            "p": round(p, 4), "members": n}


def select_layout(layout: str, games: int = 10, train_seeds: tuple[int, ...] = (0, 1, 2), log=print) -> dict:
    """Validation results and the chosen configuration of one layout (see the module doc)."""
    from mesh.agents.registry import make_agent
    from mesh.learn.validation_population import build_folds

    lay = load_layout(layout)
    k = _k(layout)
    folds = build_folds(layout, log=log)
    n_pol = k + 1
    # per fold: S (2, M, P) mean soups per chef, q (2, M, K) belief shares; games pooled over train seeds
    S, Q, B = [], [], []
    for fold in folds:
        m = len(fold.population)
        s = np.zeros((2, m, n_pol))
        q = np.zeros((2, m, k))
        for idx in (0, 1):
            for ts in train_seeds:
                pols = _policies(lay, k, ts)
                for p in range(1, n_pol):
                    s[idx, :, p] += play_fold(pols[p], fold, layout, games, idx).mean(axis=1) / len(train_seeds)
                agent = _adaptive(lay, fold, k, ts, [0] * k)  # plays the baseline, records beliefs
                s[idx, :, 0] += play_fold(agent, fold, layout, games, idx).mean(axis=1) / len(train_seeds)
                guess = agent.belief_trace()[CHECK_STEP].argmax(axis=1).reshape(m, games)
                for j in range(k):
                    q[idx, :, j] += (guess == j).mean(axis=1) / len(train_seeds)
        S.append(s)
        Q.append(q)
        B.append(np.array(fold.member_labels(), dtype=object))
    S_all = np.concatenate(S, axis=1)
    Q_all = np.concatenate(Q, axis=1)
    labels = np.concatenate(B)
    policies = ["baseline"] + [f"strategy:{j}" for j in range(k)]
    fixed = {pol: [round(float(S_all[i, :, p].mean()), 4) for i in (0, 1)] for p, pol in enumerate(policies)}
    oracle = [paired(S_all[i].max(axis=1) - S_all[i, :, 0]) for i in (0, 1)]
    fixed_vs = {pol: [paired(S_all[i, :, p] - S_all[i, :, 0]) for i in (0, 1)] for p, pol in enumerate(policies)
                if p > 0}
    # identification on validation: belief at 30 s against the chef's team label (train fit's labels)
    known = np.array([lab is not None for lab in labels])
    ident = float(np.mean([Q_all[i, known, :][np.arange(known.sum()), labels[known].astype(int)].mean()
                           for i in (0, 1)]))
    base = S_all[:, :, 0]
    rows = {}
    for name, rule, thr, kind in CANDIDATES:
        diff = [[], []]
        cand = np.zeros((2, 0))
        tables = []
        for f, fold in enumerate(folds):
            other = [g for g in range(len(folds)) if g != f]
            resp = fit_response(np.concatenate([S[g] for g in other], axis=1),
                                np.concatenate([Q[g] for g in other], axis=1), kind)
            tables.append(resp.tolist())
            got = np.zeros((2, len(fold.population)))
            for idx in (0, 1):
                for ts in train_seeds:
                    agent = _adaptive(lay, fold, k, ts, resp, rule, thr)
                    got[idx] += play_fold(agent, fold, layout, games, idx).mean(axis=1) / len(train_seeds)
            cand = np.concatenate([cand, got], axis=1)
        for i in (0, 1):
            diff[i] = paired(cand[i] - base[i])
        rows[name] = {"rule": rule, "threshold": thr, "response_kind": kind, "cross_fitted_response": tables,
                      "soups": [round(float(cand[i].mean()), 4) for i in (0, 1)], "vs_baseline": diff}
        log(f"{layout}: {name}: soups {rows[name]['soups']} vs baseline "
            f"{[round(float(base[i].mean()), 3) for i in (0, 1)]}: diff {[d['diff'] for d in diff]}")
    refs = {}
    for ref in ("mesh", "mesh-bayes"):
        cand = np.zeros((2, 0))
        for fold in folds:
            got = np.zeros((2, len(fold.population)))
            for idx in (0, 1):
                for ts in train_seeds:
                    kw = {} if ref == "mesh" else {"human_models": [BCAgent(p) for p in fold.bc_k]}
                    agent = make_agent(ref, lay, train_seed=ts)
                    if kw:
                        agent.human_models = kw["human_models"]
                    got[idx] += play_fold(agent, fold, layout, games, idx).mean(axis=1) / len(train_seeds)
            cand = np.concatenate([cand, got], axis=1)
        refs[ref] = {"soups": [round(float(cand[i].mean()), 4) for i in (0, 1)],
                     "vs_baseline": [paired(cand[i] - base[i]) for i in (0, 1)]}
    score = {name: min(r["vs_baseline"][i]["diff"] for i in (0, 1)) for name, r in rows.items()}
    best = max(score, key=score.get)
    if score[best] > 0:
        _, rule, thr, kind = next(c for c in CANDIDATES if c[0] == best)
        choice = {"candidate": best, "rule": rule, "threshold": thr, "gamma": GAMMA,
                  "response": fit_response(S_all, Q_all, kind).tolist()}
    else:
        choice = {"candidate": "generalist", "rule": "commit", "threshold": 0.9, "gamma": GAMMA,
                  "response": [[0] * k, [0] * k]}
    log(f"{layout}: chosen {choice}")
    return {"layout": layout, "k": k, "games_per_member_per_position": games * len(train_seeds),
            "train_seeds": list(train_seeds), "members": int(S_all.shape[1]),
            "folds": [{"teams": sorted(dict.fromkeys(t for t, _ in f.population.members)),
                       "members": len(f.population)} for f in folds],
            "member_labels": [None if lab is None else int(lab) for lab in labels],
            "fixed_policies_soups": fixed, "fixed_vs_baseline": fixed_vs, "oracle_vs_baseline": oracle,
            "identification_30s": round(ident, 4), "candidates": rows, "references": refs,
            "score_min_diff": score, "choice": choice}


def write_choice(result: dict, root: Path) -> Path:
    """``<root>/train/<layout>/adaptive.json`` with the choice and the command that made it."""
    from mesh.learn import artifacts

    path = Path(root) / "train" / result["layout"] / f"{CHOICE_FILE}.json"
    return artifacts.write_manifest(path, "python -m mesh.evaluate.select_adaptive " + " ".join(sys.argv[1:]),
                                    0, {k: v for k, v in result.items() if k != "choice"},
                                    {"games": result["games_per_member_per_position"],
                                     "train_seeds": result["train_seeds"], "gamma": GAMMA,
                                     "check_step": CHECK_STEP}, choice=result["choice"],
                                    kind="adaptive-choice", layout=result["layout"], protocol="train")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mesh.evaluate.select_adaptive", description=__doc__.split("\n")[0])
    ap.add_argument("--layout", action="append", choices=LAYOUTS, help="layouts (default: all five)")
    ap.add_argument("--games", type=int, default=10, help="games per validation chef per position and seed")
    ap.add_argument("--train-seed", type=int, action="append", help="PPO training seeds (default 0 1 2)")
    ap.add_argument("--write", type=Path, default=None, help="library root to write <layout>/adaptive.json into")
    ap.add_argument("--json", type=Path, default=None, help="write all results to this JSON file")
    a = ap.parse_args(argv)
    out = []
    for layout in a.layout or LAYOUTS:
        t0 = time.perf_counter()
        res = select_layout(layout, a.games, tuple(a.train_seed or (0, 1, 2)))
        res["seconds"] = round(time.perf_counter() - t0, 1)
        out.append(res)
        if a.write:
            print(f"wrote {write_choice(res, a.write)}")
    if a.json:
        from mesh.paths import atomic_write_text

        atomic_write_text(a.json, json.dumps(out, indent=1) + "\n")
    for r in out:
        print(f"{r['layout']}: oracle {[o['diff'] for o in r['oracle_vs_baseline']]}, "
              f"identification@30s {r['identification_30s']}, chosen {r['choice']['candidate']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
