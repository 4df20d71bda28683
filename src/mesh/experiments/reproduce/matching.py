"""The strategy-matching sections of the reproduce report: ground truth, human models, and per layout
whether the 2019 people show strategies an adaptive partner can exploit (also the ``matching-report``
experiment's, from saved numbers).

Every finding sentence is written here from the numbers (:mod:`mesh.experiments.ground_truth.evaluation`,
:mod:`mesh.evaluate.human_models`, and the population and identification sections of
:mod:`mesh.experiments.reproduce.evaluations`).
"""

from __future__ import annotations

import numpy as np

from mesh.evaluate import human_models
from mesh.evaluate.significance import cohen_kappa
from mesh.experiments.ground_truth import evaluation as ground_truth
from mesh.experiments.ground_truth.agents import GENERALIST, POOL, pool_command
from mesh.policies import artifacts

KAPPA_CHANCE = 0.2  # identification counts as above chance beyond this κ


def ready_layouts(layouts: list[str], train_seed: int = 0) -> list[str]:
    """The layouts whose ground-truth pool and pool generalist (of ``train_seed``) are in the library."""
    return [lay for lay in layouts if artifacts.artifact_path("train", lay, POOL).exists()
            and artifacts.artifact_path("train", lay, artifacts.seeded_name(GENERALIST, train_seed)).exists()]


def response_seeds(layouts: list[str], train_seeds: tuple[int, ...]) -> tuple[int, ...]:
    """The training seeds whose pool generalist exists in every one of ``layouts``."""
    return tuple(s for s in train_seeds if len(ready_layouts(layouts, s)) == len(layouts))


def step_ground_truth(layouts: list[str], train_seeds: tuple[int, ...], games: int) -> tuple[list[str], dict]:
    """The ground-truth section for the layouts whose pool and responses are in the library (the
    others listed with the command that makes them)."""
    have = ready_layouts(layouts, train_seeds[0])
    missing = [lay for lay in layouts if lay not in have]
    seeds = response_seeds(have, train_seeds)
    note = ([f"Layouts without a ground-truth pool and its responses, not evaluated here: {', '.join(missing)} "
             f"(`{pool_command(missing[0])}`, one --layout per layout)."] if missing else [])
    if not have:
        return (["## Ground truth: partners whose strategy is known", "",
                 "No layout has a ground-truth pool with its responses.", *note, ""],
                {"layouts": have, "missing": missing, "results": []})
    results = ground_truth.holm_across_layouts([ground_truth.evaluate_layout(lay, games, seeds) for lay in have])
    lines = ground_truth.report_lines(results)
    return lines[:2] + note + ([""] if note else []) + lines[2:], {"layouts": have, "missing": missing,
                                                                  "train_seeds": list(seeds), "results": results}


def step_human_models(layouts: list[str]) -> tuple[list[str], dict]:
    """How distinct the held-out population's members are."""
    return human_models.report(layouts)


def _sentence(text: str) -> str:
    return text[:1].upper() + text[1:] + "."


def people_verdicts(layouts: list[str], population: dict, unseen: dict, rule: str, truth: dict,
                    agent: str = "mesh-adapt", control: str = "baseline+1M") -> list[str]:
    """Per layout: do the 2019 people show strategies an adaptive partner can exploit? Three measured
    conditions: the held-out teams hold two or more labels, the belief names them beyond chance
    (κ > 0.2 at 30 s), and the adaptive agent beats the equal-compute control (Holm) in a seat."""
    rows = population["control"].get(f"{rule}/{agent}", [])
    gt = {r["layout"]: r for r in truth.get("results", [])}
    lines = ["## Can an adaptive partner exploit the 2019 people's strategies?", "",
             f"Per layout, from the numbers above: the labels of the held-out teams, `{agent}`'s belief against them "
             f"at 30 s (κ), and `{agent}` against the equal-compute control `{control}` (Holm over the {len(rows)} cells); "
             "beside it, where a ground-truth pool exists, the same pipeline on partners whose strategy is known.", ""]
    for lay in layouts:
        u = unseen.get(lay, {}).get(agent)
        if u is None:
            continue
        labels = int(np.count_nonzero(u["label_counts"]))
        kappa = u["kappa"]["30s"]
        cells = [r for r in rows if r["layout"] == lay]
        wins = [r for r in cells if r["verdict_holm"] == "wins"]
        why = []
        if labels < 2:
            why.append("every held-out team carries one strategy label, so there is nothing to tell apart")
        if not kappa > KAPPA_CHANCE:
            why.append(f"the belief does not name the held-out teams' labels beyond chance (κ {kappa:.2f})")
        if not wins:
            diffs = ", ".join(f"{r['diff']:+.2f}" for r in cells)
            why.append(f"`{agent}` is not Holm-significantly ahead of `{control}` in either seat ({diffs})")
        verdict = "yes" if not why else "no"
        text = (f"* **{lay}: {verdict}.** " + ("Two or more labels, belief κ "
                                              f"{kappa:.2f}, and a Holm-significant gain over the control."
                                              if not why else _sentence("; ".join(why))))
        g = gt.get(lay)
        if g is not None:
            text += _truth_clause(g, bool(why))
        lines.append(text)
    return lines + [""]


def _truth_clause(g: dict, short: bool) -> str:
    """What the ground truth of a layout says beside the verdict on people: does the belief name
    known classes, and does matching pay with them (``gt-adapt`` against the pool generalist,
    uncorrected and Holm over the cells of every evaluated layout)?"""
    ident = g["identification"]["gt-adapt"]
    gain = float(np.mean([r["diff"] for r in g["oracle_gain"]]))
    rows = g.get("comparisons", {}).get("gt-adapt vs gt_generalist", [])
    diffs = ", ".join(f"{r['diff']:+.2f}" for r in rows)
    raw = sum(r["verdict"] == "wins" for r in rows)
    holm = sum(r["verdict_holm"] == "wins" for r in rows)
    identifies = ident["kappa"]["30s"] > 0.8
    text = (f" On ground truth the same pipeline names the partner's class at 30 s with κ "
            f"{ident['kappa']['30s']:.2f}, the matched response gains {gain:+.2f} soups per game over the pool "
            f"generalist, and `gt-adapt` gains {diffs} over it")
    if not short:
        return text + "."
    if identifies and (holm or gain >= 0.5):
        return text + (" (Holm-significant in a seat), so the pipeline exploits known strategies here and the shortfall "
                       "with people lies in the people (no separable, exploitable strategies).")
    if identifies and raw:
        return text + (f" (significant in {raw} seat{'s' if raw > 1 else ''} uncorrected, in none after Holm): with "
                       "known strategies matching pays a little, too little to show with people.")
    if identifies:
        return text + (": the belief works, but even with known strategies the class responses leave nothing to "
                       "exploit, so in this layout adapting has not paid with any partner measured.")
    return text + ", so identification fails on ground truth as well."


def kappa_lines(unseen: dict, agents: tuple[str, ...] = ("mesh", "mesh-bc", "mesh-bayes", "mesh-adapt")) -> list[str]:
    """Accuracy with Cohen's κ beside it for identification of unseen people (``unseen``: the
    reproduce summary's ``identification.unseen``), κ computed from its confusion tables."""
    lines = ["| layout | labels held by test teams | largest share | " + " | ".join(f"{a} acc / κ 30 s" for a in agents)
             + " |", "|---|---|---|" + "---|" * len(agents)]
    for lay, res in unseen.items():
        for a in agents:
            res[a].setdefault("kappa", {c: cohen_kappa(m) for c, m in res[a]["confusion"].items()})
        first = res[agents[0]]
        lines.append(f"| {lay} | {int(np.count_nonzero(first['label_counts']))} | {res['chance']:.2f} | "
                     + " | ".join(f"{res[a]['accuracy']['30s']:.2f} / {res[a]['kappa']['30s']:.2f}" for a in agents)
                     + " |")
    return lines


__all__ = ["kappa_lines", "ready_layouts", "response_seeds", "step_ground_truth", "step_human_models", "people_verdicts"]
