"""Choose MESH-adapt's configuration on a validation split of the train teams (never the test split).

``mesh run select-adaptive [--layout L ...] [--games G] [--write DIR] [--json PATH]``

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

A candidate is admissible when its paired difference from the baseline is at least 0 in both
positions; the chosen one is the admissible candidate with the largest sum of the two differences
(the plain baseline, 0, when none is above it), over both generalists. Its response table is then refitted on both folds and written to
``<DIR>/train/<layout>/adaptive.json`` (``--write``), where ``mesh-adapt`` reads it.
Reference agents (``mesh``, ``mesh-bayes``) are scored too, with the fold's own human models.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import stats

from mesh.agents.adaptive import CHOICE_FILE, AdaptiveAgent
from mesh.agents.bc_agent import BCAgent
from mesh.agents.members import PopulationAgent
from mesh.agents.moe import strategy_count
from mesh.agents.ppo_agent import PPOAgent
from mesh.agents.registry import make_agent
from mesh.env.layout import load_layout
from mesh.experiments import ConfigError, command_line
from mesh.learn.population_ppo import popgen_job, train_popgen
from mesh.learn.ppo import batches, train_many
from mesh.learn.validation_population import build_folds, validation_dir
from mesh.paths import atomic_write_text
from mesh.policies import artifacts
from mesh.policies.ppo import PPOPolicy
from mesh.rollouts.play import play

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


VALIDATION_STEPS = 1_000_000  # PPO steps of a fold's popgen (the shipped one may train longer)
TOGETHER = 6  # fold popgens trained together in one process (2 folds x 3 training seeds)


def _fold_popgen_path(layout: str, fold, train_seed: int, steps: int) -> Path:
    return validation_dir(layout) / f"popgen_fold{fold.fold}_s{train_seed}_{steps}.pt"


def train_fold_popgens(layout: str, folds, train_seeds, steps: int = VALIDATION_STEPS, together: int = TOGETHER,
                       log=print) -> None:
    """Every fold's ``popgen`` of every training seed not yet cached, ``together`` per batch trained in
    one process (:mod:`mesh.learn.ppo`; 1: one at a time, as :func:`fold_popgen` trains them)."""
    todo = [(fold, ts) for fold in folds for ts in train_seeds if not _fold_popgen_path(layout, fold, ts, steps).exists()]
    for batch in batches(todo, together):
        if together == 1:
            fold_popgen(layout, *batch[0], steps=steps, log=log)
            continue
        paths = [_fold_popgen_path(layout, fold, ts, steps) for fold, ts in batch]
        jobs = [popgen_job(layout, fold.partners, steps, ts, path.parent / "runs" / f"{path.stem}-multi")
                for (fold, ts), path in zip(batch, paths, strict=True)]
        t0 = time.perf_counter()
        for res, path in zip(train_many(jobs), paths, strict=True):
            artifacts.save_model(path, res.payload)
        log(f"{layout}/popgen of folds and seeds {[(f.fold, ts) for f, ts in batch]}: {steps} steps each, together, "
            f"in {time.perf_counter() - t0:.0f}s")


def fold_popgen(layout: str, fold, train_seed: int, steps: int = VALIDATION_STEPS, log=print):
    """The fold's ``popgen``: the baseline of ``train_seed`` fine-tuned with the chefs outside the fold
    (cached under ``$MESH_CACHE/validation/<layout>/``)."""
    path = _fold_popgen_path(layout, fold, train_seed, steps)
    if not path.exists():
        work = validation_dir(layout) / "runs" / path.stem
        payload, _ = train_popgen(layout, fold.partners, steps, train_seed, work, log=log)
        artifacts.save_model(path, payload)
    return PPOAgent(PPOPolicy.from_payload(artifacts.load_model(path)), name="popgen")


def _policies(layout, k: int, train_seed: int, generalist=None):
    first = generalist if generalist is not None else make_agent("baseline", layout, train_seed=train_seed)
    return [first] + [make_agent(f"strategy:{j}", layout, train_seed=train_seed) for j in range(k)]


def _adaptive(layout, fold, k: int, train_seed: int, response, rule="commit", threshold=0.9,
              generalist=None) -> AdaptiveAgent:
    humans = [BCAgent(p) for p in fold.bc_k]
    return AdaptiveAgent(_policies(layout, k, train_seed, generalist), humans, response, gamma=GAMMA,
                         threshold=threshold, rule=rule)


def play_fold(agent, fold, layout, games: int, idx: int, seed: int = 0):
    """``agent`` with every chef of ``fold`` (``games`` each) at position ``idx``: (soups (M, G), agent)."""
    partner = PopulationAgent(fold.population, games_per_member=games)
    m = len(fold.population)
    roll = play(agent, partner, layout, games * m, seed=seed + 7919 * idx, agent_index=idx)
    return roll.soups.reshape(m, games).astype(float)


def _k(layout: str) -> int:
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


def select_layout(layout: str, games: int = 10, train_seeds: tuple[int, ...] = (0, 1, 2),
                  generalist: str = "baseline", references: bool = True, log=print) -> dict:
    """Validation results and the chosen configuration of one layout with one generalist (policy 0:
    ``baseline``, or ``popgen`` trained per fold on the chefs outside it); see the module doc."""
    lay = load_layout(layout)
    k = _k(layout)
    folds = build_folds(layout, log=log)
    n_pol = k + 1

    if generalist != "baseline":
        train_fold_popgens(layout, folds, train_seeds, log=log)

    def gen(fold, ts):
        return None if generalist == "baseline" else fold_popgen(layout, fold, ts, log=log)

    # per fold: S (2, M, P) mean soups per chef, q (2, M, K) belief shares, base (2, M) the baseline's
    S, Q, B, BASE = [], [], [], []
    for fold in folds:
        m = len(fold.population)
        s = np.zeros((2, m, n_pol))
        q = np.zeros((2, m, k))
        base = np.zeros((2, m))
        for idx in (0, 1):
            for ts in train_seeds:
                pols = _policies(lay, k, ts)
                for p in range(1, n_pol):
                    s[idx, :, p] += play_fold(pols[p], fold, layout, games, idx).mean(axis=1) / len(train_seeds)
                agent = _adaptive(lay, fold, k, ts, [0] * k, generalist=gen(fold, ts))  # plays the generalist
                s[idx, :, 0] += play_fold(agent, fold, layout, games, idx).mean(axis=1) / len(train_seeds)
                guess = agent.belief_trace()[CHECK_STEP].argmax(axis=1).reshape(m, games)
                for j in range(k):
                    q[idx, :, j] += (guess == j).mean(axis=1) / len(train_seeds)
                if generalist != "baseline":
                    base[idx] += play_fold(pols[0], fold, layout, games, idx).mean(axis=1) / len(train_seeds)
        if generalist == "baseline":
            base = s[:, :, 0].copy()
        S.append(s)
        Q.append(q)
        BASE.append(base)
        B.append(np.array(fold.member_labels(), dtype=object))
    S_all = np.concatenate(S, axis=1)
    Q_all = np.concatenate(Q, axis=1)
    base = np.concatenate(BASE, axis=1)
    labels = np.concatenate(B)
    policies = [generalist] + [f"strategy:{j}" for j in range(k)]
    fixed = {pol: [round(float(S_all[i, :, p].mean()), 4) for i in (0, 1)] for p, pol in enumerate(policies)}
    fixed["baseline"] = [round(float(base[i].mean()), 4) for i in (0, 1)]
    oracle = [paired(np.maximum(S_all[i].max(axis=1), base[i]) - base[i]) for i in (0, 1)]
    fixed_vs = {pol: [paired(S_all[i, :, p] - base[i]) for i in (0, 1)] for p, pol in enumerate(policies)
                if pol != "baseline"}
    # identification on validation: belief at 30 s against the chef's team label (train fit's labels)
    known = np.array([lab is not None for lab in labels])
    ident = float(np.mean([Q_all[i, known, :][np.arange(known.sum()), labels[known].astype(int)].mean()
                           for i in (0, 1)]))
    rows = {"generalist": {"rule": "commit", "threshold": 0.9, "response_kind": "none",
                           "soups": [round(float(S_all[i, :, 0].mean()), 4) for i in (0, 1)],
                           "vs_baseline": [paired(S_all[i, :, 0] - base[i]) for i in (0, 1)]}}
    for name, rule, thr, kind in CANDIDATES:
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
                    if not resp.any():  # every response is the generalist: its games are those already played
                        got[idx] = S[f][idx, :, 0]
                        break
                    agent = _adaptive(lay, fold, k, ts, resp, rule, thr, generalist=gen(fold, ts))
                    got[idx] += play_fold(agent, fold, layout, games, idx).mean(axis=1) / len(train_seeds)
            cand = np.concatenate([cand, got], axis=1)
        rows[name] = {"rule": rule, "threshold": thr, "response_kind": kind, "cross_fitted_response": tables,
                      "soups": [round(float(cand[i].mean()), 4) for i in (0, 1)],
                      "vs_baseline": [paired(cand[i] - base[i]) for i in (0, 1)]}
    for name, r in rows.items():
        log(f"{layout} [{generalist}]: {name}: soups {r['soups']} vs baseline "
            f"{fixed['baseline']}: diff {[d['diff'] for d in r['vs_baseline']]}")
    refs = {}
    for ref in ("mesh", "mesh-bayes") if references else ():
        cand = np.zeros((2, 0))
        for fold in folds:
            got = np.zeros((2, len(fold.population)))
            for idx in (0, 1):
                for ts in train_seeds:
                    agent = make_agent(ref, lay, train_seed=ts)
                    if ref == "mesh-bayes":  # the fold's own human models, as for MESH-adapt
                        agent.human_models = [BCAgent(p) for p in fold.bc_k]
                    got[idx] += play_fold(agent, fold, layout, games, idx).mean(axis=1) / len(train_seeds)
            cand = np.concatenate([cand, got], axis=1)
        refs[ref] = {"soups": [round(float(cand[i].mean()), 4) for i in (0, 1)],
                     "vs_baseline": [paired(cand[i] - base[i]) for i in (0, 1)]}
    # admissible: no position below the baseline; score: the paired difference summed over positions
    score = {name: round(sum(d["diff"] for d in r["vs_baseline"]), 4) if min(d["diff"] for d in r["vs_baseline"]) >= 0
             else None for name, r in rows.items()}
    ok = {n: v for n, v in score.items() if v is not None}
    best = max(ok, key=ok.get) if ok else "generalist"
    if best != "generalist" and ok[best] > 0:
        _, rule, thr, kind = next(c for c in CANDIDATES if c[0] == best)
        response = fit_response(S_all, Q_all, kind).tolist()
    else:
        best, rule, thr, response = "generalist", "commit", 0.9, [[0] * k, [0] * k]
    choice = {"candidate": best, "generalist": generalist, "rule": rule, "threshold": thr, "gamma": GAMMA,
              "response": response, "score": ok.get(best) or 0.0}
    if best == "generalist" and generalist != "baseline" and score["generalist"] is None:
        choice["score"] = -1.0  # the generalist itself is below the baseline somewhere: not eligible
    log(f"{layout} [{generalist}]: chosen {choice}")
    return {"layout": layout, "k": k, "generalist": generalist, "games_per_member_per_position": games,
            "train_seeds": list(train_seeds), "members": int(S_all.shape[1]),
            "folds": [{"teams": sorted(dict.fromkeys(t for t, _ in f.population.members)),
                       "members": len(f.population)} for f in folds],
            "member_labels": [None if lab is None else int(lab) for lab in labels],
            "fixed_policies_soups": fixed, "fixed_vs_baseline": fixed_vs, "oracle_vs_baseline": oracle,
            "identification_30s": round(ident, 4), "candidates": rows, "references": refs,
            "score_min_diff": score, "choice": choice}


def choose(results: list[dict]) -> dict:
    """Of one layout's results (one per generalist), the choice with the largest score; the plain
    baseline (score 0) when none beats it."""
    best = max(results, key=lambda r: r["choice"]["score"])
    return best if best["choice"]["score"] > 0 else next(r for r in results if r["generalist"] == "baseline")


def write_choice(result: dict, root: Path, command: str) -> Path:
    """``<root>/train/<layout>/adaptive.json`` with the choice and ``command``, the command that made it."""
    path = Path(root) / "train" / result["layout"] / f"{CHOICE_FILE}.json"
    return artifacts.write_manifest(path, command,
                                    0, {k: v for k, v in result.items() if k != "choice"},
                                    {"gamma": GAMMA, "check_step": CHECK_STEP,
                                     "validation_steps": VALIDATION_STEPS}, choice=result["choice"],
                                    kind="adaptive-choice", layout=result["layout"], protocol="train")


def _ci(d: dict) -> str:
    return f"{d['diff']:+.2f} [{d['ci_low']:+.2f}, {d['ci_high']:+.2f}]"


def report(results: list[dict]) -> str:
    """Markdown: every candidate's validation soups and paired difference from the baseline."""
    lines = ["| layout | generalist | candidate | chef 0: soups, vs baseline [95% CI] | chef 1: soups, vs baseline "
             "[95% CI] | score |", "|---|---|---|---|---|---|"]
    for r in results:
        for g in r["by_generalist"]:
            base = g["fixed_policies_soups"]["baseline"]
            if g["generalist"] == "baseline":
                lines.append(f"| {r['layout']} | – | baseline | {base[0]:.2f} | {base[1]:.2f} | 0 |")
            rows = dict(g["candidates"])
            rows.update({f"ref {n}": {"soups": v["soups"], "vs_baseline": v["vs_baseline"]}
                         for n, v in g.get("references", {}).items()})
            for name, c in rows.items():
                sc = g["score_min_diff"].get(name, "")
                sc = "not admissible" if sc is None else (f"{sc:+.2f}" if sc != "" else "")
                lines.append(f"| {r['layout']} | {g['generalist']} | {name} | {c['soups'][0]:.2f}, "
                             f"{_ci(c['vs_baseline'][0])} | {c['soups'][1]:.2f}, {_ci(c['vs_baseline'][1])} | {sc} |")
            lines.append(f"| {r['layout']} | {g['generalist']} | per-chef oracle (not an agent) | "
                         f"{_ci(g['oracle_vs_baseline'][0])} | {_ci(g['oracle_vs_baseline'][1])} | |")
    lines += ["", "| layout | chosen generalist | chosen candidate | response (chef 0; chef 1) | identification "
              "at 30 s (validation) |", "|---|---|---|---|---|"]
    for r in results:
        c = r["choice"]
        g = next(x for x in r["by_generalist"] if x["generalist"] == c["generalist"])
        lines.append(f"| {r['layout']} | {c['generalist']} | {c['candidate']} | {c['response'][0]}; "
                     f"{c['response'][1]} | {g['identification_30s']:.2f} |")
    return "\n".join(lines)


@dataclass
class Config:
    """What the selection plays, and where its choice and results go."""

    layout: list[str] = field(default_factory=list, metadata={"help": "Layouts (default: all five; repeatable)."})
    games: int = field(default=10, metadata={"help": "Games per validation chef per position and seed."})
    train_seed: list[int] = field(default_factory=list, metadata={"help": "PPO training seeds (default 0 1 2)."})
    write: Path | None = field(default=None,
                               metadata={"help": "Library root to write <layout>/adaptive.json into."})
    json: Path | None = field(default=None, metadata={"help": "Write all results to this JSON file."})
    generalist: list[str] = field(default_factory=list, metadata={
        "help": "Generalists to try, baseline or popgen (default both; popgen trains one PPO per fold and seed)."})
    popgen_seed: list[int] = field(default_factory=list, metadata={
        "help": "PPO training seeds of the popgen candidates (default: the --train-seed ones; each is one "
                "training per fold)."})
    report: Path | None = field(default=None, metadata={
        "help": "Print the markdown report of a saved --json result and stop (plays nothing)."})

    def __post_init__(self) -> None:
        bad = [x for x in self.layout if x not in LAYOUTS]
        if bad:
            raise ConfigError(f"unknown layout '{bad[0]}'; the layouts are {', '.join(LAYOUTS)}.")
        bad = [x for x in self.generalist if x not in ("baseline", "popgen")]
        if bad:
            raise ConfigError(f"unknown generalist '{bad[0]}'; choose baseline or popgen.")
        if self.games < 1:
            raise ConfigError(f"--games must be at least 1, not {self.games}.")


def main(config: Config) -> int:
    """Select per layout (or print a saved report); write the choices and results where asked."""
    a = config
    if a.report:
        print(report(json.loads(a.report.read_text())))
        return 0
    command = command_line("select-adaptive", config)
    out = []
    for layout in a.layout or LAYOUTS:
        t0 = time.perf_counter()
        results = []
        for g in a.generalist or ("baseline", "popgen"):
            seeds = tuple(a.train_seed or (0, 1, 2))
            if g == "popgen" and a.popgen_seed:
                seeds = tuple(a.popgen_seed)
            results.append(select_layout(layout, a.games, seeds, generalist=g, references=g == "baseline"))
        res = {"layout": layout, "by_generalist": results, "choice": choose(results)["choice"],
               "seconds": round(time.perf_counter() - t0, 1)}
        out.append(res)
        print(f"{layout}: chosen {res['choice']}")
        if a.write:
            print(f"wrote {write_choice(res, a.write, command)}")
    if a.json:
        atomic_write_text(a.json, json.dumps(out, indent=1) + "\n")
    for r in out:
        for g in r["by_generalist"]:
            print(f"{r['layout']} [{g['generalist']}]: oracle {[o['diff'] for o in g['oracle_vs_baseline']]}, "
                  f"identification@30s {g['identification_30s']}, score {g['score_min_diff']}")
        print(f"{r['layout']}: chosen {r['choice']['generalist']} / {r['choice']['candidate']}")
    return 0
