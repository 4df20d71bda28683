"""MESH's simulation experiments: agent-vs-partner comparisons, strategy identification, cross-play.

All functions play library agents by name on the batched harness (:func:`mesh.rollouts.play.play`)
and return plain dicts / DataFrames; :mod:`mesh.evaluate.results` turns them into tables and figures.
"""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import pandas as pd
from scipy import stats

from mesh.agents.library import load
from mesh.agents.moe import strategy_count
from mesh.env.engine import Engine
from mesh.env.features import featurize
from mesh.env.layout import load_layout
from mesh.evaluate.population import games_for
from mesh.paths import atomic_write_text
from mesh.policies import artifacts
from mesh.rollouts.fluency import fluency_metrics
from mesh.rollouts.play import FLUENCY_KEYS, play
from mesh.strategy.artefacts import load_result

STEP_S = 0.15  # seconds per step (the recorded 150 ms)


def _load(name: str, layout: str, protocol: str, seed: int | None, train_seed: int = 0,
          action_rule: str | None = None):
    return load(name, layout, protocol=protocol, seed=seed, train_seed=train_seed, action_rule=action_rule)


def per_game(agent: str, partner: str, layout: str, games: int, seed: int, agent_index: int,
             protocol: str = "train", horizon: int = 400, partner_protocol: str | None = None,
             train_seed: int = 0, action_rule: str | None = None) -> pd.DataFrame:
    """One row per game: soups, reward and fluency of ``agent`` with ``partner`` at ``agent_index``;
    PPO agents (and MESH's experts) are those of PPO training seed ``train_seed``; ``action_rule`` is
    the agent's (the partner keeps its own). With the partner ``h_population`` ``games`` is per
    member (game i with member i // games) and each row names its ``member``."""
    a = _load(agent, layout, protocol, seed, train_seed, action_rule)
    p = _load(partner, layout, partner_protocol or protocol, seed + 1, train_seed)
    games = games_for(p, games)
    roll = play(a, p, layout, games, seed=seed + 7919 * agent_index, agent_index=agent_index, horizon=horizon)
    members = getattr(p, "game_member_names", None)
    human = 1 - agent_index
    rows = []
    soups = roll.soups
    for g in range(games):
        flu = fluency_metrics(roll.actions[:, g], roll.codes[:, g], human, moved=roll.moved[:, g])
        rows.append({"layout": layout, "agent": agent, "partner": partner, "agent_index": agent_index, "game": g,
                     "seed": seed, "train_seed": train_seed, "soups": int(soups[g]), "reward": float(roll.total_reward[g]),
                     "member": None if members is None else str(members[g]),
                     **{k: float(flu[k]) for k in FLUENCY_KEYS}})
    return pd.DataFrame(rows)


def compare(agents: list[str], partner: str, layouts: list[str], games: int, seeds: list[int],
            protocol: str = "train", horizon: int = 400, progress: Callable[[], None] | None = None,
            train_seeds: tuple[int, ...] = (0,), action_rule: str | None = None) -> pd.DataFrame:
    """Every agent with ``partner`` in every layout, both positions, each evaluation seed and PPO
    training seed, all under one ``action_rule``: a per-game table."""
    frames = []
    for layout in layouts:
        for agent in agents:
            for idx in (0, 1):
                for train_seed in train_seeds:
                    for seed in seeds:
                        frames.append(per_game(agent, partner, layout, games, seed, idx, protocol, horizon,
                                               train_seed=train_seed, action_rule=action_rule))
                        if progress:
                            progress()
    return pd.concat(frames, ignore_index=True)


def welch_table(df: pd.DataFrame, a: str, b: str, measure: str = "soups") -> pd.DataFrame:
    """Per layout and position: mean ± SD of ``measure`` for agents a and b, and Welch's t-test p-value."""
    rows = []
    for (layout, idx), g in df.groupby(["layout", "agent_index"], sort=False):
        xa = g.loc[g["agent"] == a, measure].to_numpy(float)
        xb = g.loc[g["agent"] == b, measure].to_numpy(float)
        if len(xa) < 2 or len(xb) < 2:
            continue
        t, p = stats.ttest_ind(xa, xb, equal_var=False)
        rows.append({"layout": layout, "agent_index": int(idx), f"{a}_mean": xa.mean(), f"{a}_sd": xa.std(ddof=1),
                     f"{b}_mean": xb.mean(), f"{b}_sd": xb.std(ddof=1), "diff": xa.mean() - xb.mean(),
                     "t": float(t) if np.isfinite(t) else 0.0, "p": float(p) if np.isfinite(p) else 1.0,
                     "n_a": len(xa), "n_b": len(xb)})
    return pd.DataFrame(rows)


def identification(layout: str, protocol: str = "train", games: int = 50, seed: int = 0, gamma: float | None = None,
                   horizon: int = 400, checkpoints_s: tuple[float, ...] = (30.0, 60.0),
                   train_seeds: tuple[int, ...] = (0,), agent: str = "mesh") -> dict:
    """Does MESH recognise its partner's strategy? MoE ``agent`` against every ``bc:<k>`` partner, both positions.

    Returns the confusion matrices of argmax belief vs the partner's true strategy at each checkpoint,
    accuracy, the mean time to first identification (seconds; games never identifying it count as
    not identified) and the mean belief trace per true strategy. With several ``train_seeds`` the
    MoE of each PPO training seed plays ``games`` games per position and partner, all pooled.
    """
    k = strategy_count(layout, protocol)
    steps = [min(horizon, int(round(c / STEP_S))) for c in checkpoints_s]
    confusion = {c: np.zeros((k, k), int) for c in checkpoints_s}
    first: list[list[float]] = [[] for _ in range(k)]
    never = np.zeros(k, int)
    mean_trace = np.zeros((k, horizon + 1, k))
    runs = [(idx, ts) for idx in (0, 1) for ts in train_seeds]
    for true_k in range(k):
        for idx, train_seed in runs:
            moe = load(agent, layout, protocol=protocol, seed=seed, gamma=gamma, train_seed=train_seed)
            partner = load(f"bc:{true_k}", layout, protocol=protocol, seed=seed + 1)
            play(moe, partner, layout, games, seed=seed + 31 * true_k + idx, agent_index=idx, horizon=horizon)
            trace = moe.belief_trace()  # (horizon + 1, games, k)
            mean_trace[true_k] += trace.mean(axis=1) / len(runs)
            guess = trace.argmax(axis=2)  # (T+1, games)
            for c, s in zip(checkpoints_s, steps, strict=True):
                for g in guess[s]:
                    confusion[c][true_k, g] += 1
            hit = guess[1:] == true_k  # beliefs after each observed partner action
            for g in range(games):
                where = np.flatnonzero(hit[:, g])
                if len(where):
                    first[true_k].append((where[0] + 1) * STEP_S)
                else:
                    never[true_k] += 1
    out = {"layout": layout, "protocol": protocol, "agent": agent, "k": k, "games_per_position": games * len(train_seeds),
           "gamma": moe.gamma, "train_seeds": [int(s) for s in train_seeds],
           "confusion": {f"{c:g}s": m.tolist() for c, m in confusion.items()},
           "accuracy": {f"{c:g}s": float(np.trace(m) / m.sum()) for c, m in confusion.items()},
           "time_to_identify_s": [float(np.mean(f)) if f else None for f in first],
           "never_identified": never.tolist(),
           "mean_belief_trace": mean_trace[:, :: max(1, horizon // 40)].round(4).tolist()}
    return out


def likelihood_identification(layout: str, protocol: str = "train", games: int = 25, seed: int = 0,
                              horizon: int = 400, agent: str = "baseline", train_seed: int = 0) -> dict:
    """Offline check of what can be identified: ``agent`` plays every ``bc:<k>`` partner (both
    positions); afterwards each candidate human model scores the partner's actions of a whole game
    (summed log-likelihood) and the best-scoring one is the guess. Candidates: the BC models
    ``bc_<j>`` and, as Algorithm 2 uses them, the strategy policies ``strategy:<j>`` from the
    partner's seat. Returns both confusion matrices (rows: true strategy) and accuracies.
    """
    k = strategy_count(layout, protocol)
    models = {"bc": [load(f"bc:{j}", layout, protocol=protocol).policy for j in range(k)],
              "policy": [load(f"strategy:{j}", layout, protocol=protocol, train_seed=train_seed).policy
                         for j in range(k)]}
    confusion = {name: np.zeros((k, k), int) for name in models}
    rows = np.arange(games)
    for true_k in range(k):
        for idx in (0, 1):
            roll = play(load(agent, layout, protocol=protocol, seed=seed, train_seed=train_seed),
                        load(f"bc:{true_k}", layout, protocol=protocol, seed=seed + 1), layout, games,
                        seed=seed + 31 * true_k + idx, agent_index=idx, horizon=horizon)
            eng = Engine(load_layout(layout))
            state = eng.reset(games)
            ll = {name: np.zeros((games, k)) for name in models}
            for t in range(horizon):
                obs = featurize(eng.layout, state)[:, 1 - idx]
                a_h = roll.actions[t, :, 1 - idx].astype(np.int64)
                for name, pols in models.items():
                    for j, pol in enumerate(pols):
                        ll[name][:, j] += np.log(np.maximum(pol.probs(obs)[rows, a_h], 1e-9))
                eng.step(state, roll.actions[t].astype(np.int64), check=False)
            for name in models:
                for guess in ll[name].argmax(axis=1):
                    confusion[name][true_k, guess] += 1
    return {"layout": layout, "protocol": protocol, "k": k, "agent": agent, "games_per_position": games,
            "confusion": {n: m.tolist() for n, m in confusion.items()},
            "accuracy": {n: float(np.trace(m) / m.sum()) for n, m in confusion.items()}}


def crossplay(layout: str, protocol: str = "train", games: int = 50, seed: int = 0, horizon: int = 400,
              train_seed: int = 0) -> dict:
    """Soups of every ``strategy:<i>`` policy with every ``bc:<j>`` partner (both positions pooled).

    ``response[j]`` is the policy that does best with strategy j's partner: MESH-complement's mapping.
    """
    k = strategy_count(layout, protocol)
    mean = np.zeros((k, k))
    sd = np.zeros((k, k))
    for i in range(k):
        for j in range(k):
            soups = np.concatenate([
                per_game(f"strategy:{i}", f"bc:{j}", layout, games, seed, idx, protocol, horizon,
                         train_seed=train_seed)["soups"].to_numpy()
                for idx in (0, 1)])
            mean[i, j] = soups.mean()
            sd[i, j] = soups.std(ddof=1)
    response = mean.argmax(axis=0).tolist()
    return {"layout": layout, "protocol": protocol, "k": k, "games_per_position": games,
            "soups_mean": mean.round(4).tolist(), "soups_sd": sd.round(4).tolist(), "response": response,
            "matched_is_best": [bool(response[j] == j) for j in range(k)]}


def save_crossplay(result: dict) -> None:
    """The cross-play result beside the layout's policies in the output library (read by ``mesh-complement``)."""
    path = artifacts.artifact_dir(result["protocol"], result["layout"]) / "crossplay.json"
    atomic_write_text(path, json.dumps(result, indent=1))


def population_labels(layout: str, protocol: str = "train") -> tuple[dict[str, int], bool]:
    """Strategy label of every held-out population member's team under the ``protocol`` library's
    strategies, and whether those labels are in-sample.

    Under ``train`` the test-split teams were never fitted on: their labels are the fitted
    recogniser's predictions (``holdout_assignments``; ``mesh strategies assign``). Under ``all``
    every team was fitted on, so the labels are the fit's own assignments (in-sample).
    """
    result = load_result(layout, protocol)
    if protocol == "train":
        return {str(t): int(s) for t, s in (result.get("holdout_assignments") or {}).items()}, False
    return {str(t): int(s) for t, s in result["assignments"].items() if "-test-" in str(t)}, True


def population_identification(layout: str, protocol: str = "train", games: int = 10, seed: int = 0,
                              horizon: int = 400, checkpoints_s: tuple[float, ...] = (30.0, 60.0),
                              train_seeds: tuple[int, ...] = (0,), agent: str = "mesh",
                              action_rule: str | None = None) -> dict:
    """Does a MoE ``agent`` recognise the strategy of people it has never seen?

    It plays every member of the held-out population (``h_population``, ``games`` games per member,
    both positions, every PPO training seed); at each checkpoint its argmax belief is compared with
    the member's team label from :func:`population_labels` (members whose team has no label are left
    out and counted in ``unlabelled_members``). Returns accuracy and confusion per checkpoint,
    accuracy per member at the last checkpoint, and the share of games per label.
    """
    k = strategy_count(layout, protocol)
    labels, in_sample = population_labels(layout, protocol)
    steps = [min(horizon, int(round(c / STEP_S))) for c in checkpoints_s]
    confusion = {c: np.zeros((k, k), int) for c in checkpoints_s}
    member_hits: dict[str, list[int]] = {}
    unlabelled: set[str] = set()
    for idx in (0, 1):
        for train_seed in train_seeds:
            moe = load(agent, layout, protocol=protocol, seed=seed, train_seed=train_seed, action_rule=action_rule)
            partner = load("h_population", layout, protocol=protocol, seed=seed + 1)
            n = games_for(partner, games)
            play(moe, partner, layout, n, seed=seed + 7919 * idx, agent_index=idx, horizon=horizon)
            guess = moe.belief_trace().argmax(axis=2)  # (T+1, n)
            names = partner.game_member_names
            for g in range(n):
                trial = str(names[g]).rsplit(":", 1)[0]
                true_k = labels.get(trial)
                if true_k is None or true_k >= k:
                    unlabelled.add(str(names[g]))
                    continue
                for c, s in zip(checkpoints_s, steps, strict=True):
                    confusion[c][true_k, guess[s, g]] += 1
                member_hits.setdefault(str(names[g]), []).append(int(guess[steps[-1], g] == true_k))
    last = f"{checkpoints_s[-1]:g}s"
    return {"layout": layout, "protocol": protocol, "agent": agent, "k": k, "labels_in_sample": in_sample,
            "games_per_member_per_position": games * len(train_seeds), "train_seeds": [int(s) for s in train_seeds],
            "gamma": moe.gamma, "action_rule": moe.action_rule,
            "members": len(member_hits), "unlabelled_members": sorted(unlabelled),
            "label_counts": np.bincount([labels[m.rsplit(":", 1)[0]] for m in member_hits], minlength=k).tolist(),
            "confusion": {f"{c:g}s": m.tolist() for c, m in confusion.items()},
            "accuracy": {f"{c:g}s": float(np.trace(m) / max(1, m.sum())) for c, m in confusion.items()},
            "member_accuracy": {last: {m: float(np.mean(h)) for m, h in member_hits.items()}}}


def paired_population_table(df: pd.DataFrame, a: str, b: str, measure: str = "soups") -> pd.DataFrame:
    """Per layout and position: agents ``a`` and ``b`` paired by population member.

    Each member's mean ``measure`` with ``a`` minus its mean with ``b`` (same games and seeds); the
    mean difference over members, its 95% t confidence interval, and the paired t-test (two-sided)
    over members. Rows of ``df`` must name their ``member`` (:func:`per_game` with ``h_population``).
    """
    rows = []
    for (layout, idx), g in df.groupby(["layout", "agent_index"], sort=False):
        per = g.groupby(["member", "agent"])[measure].mean().unstack("agent")
        if a not in per or b not in per:
            continue
        per = per[[a, b]].dropna()
        d = (per[a] - per[b]).to_numpy(float)
        n = len(d)
        if n < 2:
            continue
        mean, se = float(d.mean()), float(d.std(ddof=1) / np.sqrt(n))
        half = float(stats.t.ppf(0.975, n - 1) * se) if se > 0 else 0.0
        p = float(stats.ttest_1samp(d, 0.0).pvalue) if se > 0 else (1.0 if mean == 0 else 0.0)
        rows.append({"layout": layout, "agent_index": int(idx), "members": n,
                     "games_per_member": int(len(g[g["agent"] == a]) // n),
                     f"{a}_mean": float(per[a].mean()), f"{b}_mean": float(per[b].mean()), "diff": mean,
                     "ci_low": mean - half, "ci_high": mean + half, "p": p,
                     "members_better": int((d > 0).sum()), "members_worse": int((d < 0).sum())})
    return pd.DataFrame(rows)


def paired_verdict(row: dict | pd.Series, alpha: float = 0.05) -> str:
    """``wins``, ``loses`` or ``ties`` for one paired row: the 95% CI above 0, below 0, or across 0."""
    if row["ci_low"] > 0:
        return "wins"
    if row["ci_high"] < 0:
        return "loses"
    return "ties"
