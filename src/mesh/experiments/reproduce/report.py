"""``mesh reproduce`` end to end: :func:`run` chains the steps (data → strategies → library →
evaluation) and writes the results report with its provenance and summary.

Each step is a function that does one thing and returns its numbers together with the report lines
made from them (:class:`mesh.experiments.reproduce.plan.Section`); every sentence that states a finding
is written from those numbers, never by hand (:mod:`mesh.experiments.reproduce.inputs`,
:mod:`mesh.experiments.reproduce.evaluations`). ``mesh.cli.reproduce`` only parses options.

Fair comparison rules (docs/results.md): every learned agent of a table acts under the same action
rule; the held-out population table pairs agents by person (each member plays every agent with the
same seeds); agents are never scored against a model they use inside themselves without saying so.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mesh.data.trials import store_path
from mesh.experiments.ground_truth import evaluation as ground_truth
from mesh.experiments.reproduce import document, matching
from mesh.experiments.reproduce.evaluations import (
    step_crossplay,
    step_experts,
    step_identification,
    step_population,
    step_proxy,
)
from mesh.experiments.reproduce.inputs import step_data, step_library, step_strategies
from mesh.experiments.reproduce.plan import AGENTS, BELIEF_AGENTS, COMPARED, CONTROL, PROTOCOLS, Plan, Section
from mesh.paths import atomic_write_text, portable_path
from mesh.policies import artifacts
from mesh.provenance import build_provenance, digest, file_digest, provenance_markdown, trial_store_source
from mesh.strategy.artefacts import load_result, results_from


def library_digest(protocol: str, layouts: list[str]) -> str:
    """A digest of the library the report evaluates: every manifest it reads, by content."""
    files = {}
    for lay in layouts:
        for root in artifacts.library_roots():
            for path in sorted((root / protocol / lay).glob("*.json")):
                files.setdefault(f"{lay}/{path.name}", file_digest(path))
    return digest(files)


def provenance_lines(plan: Plan, results_dir: str, counts: dict) -> tuple[list[str], dict]:
    """Where the report's numbers come from: the trial store, mesh's build, strategies, library."""
    strategies = {lay: load_result(lay, plan.protocol, Path(results_dir))["assignments"] for lay in plan.layouts}
    prov = build_provenance(
        trial_store_source(store_path()), counts,
        digests={"strategies": digest(strategies), "library": library_digest(plan.protocol, plan.layouts),
                 "plan": digest({"protocol": plan.protocol, "layouts": plan.layouts, "games": plan.proxy_games,
                                 "population_games": plan.population_games, "truth_games": plan.truth_games,
                                 "seeds": plan.seeds,
                                 "train_seeds": list(plan.train_seeds), "action_rule": plan.action_rule})},
        simulated=False)
    prov["strategies_folder"] = portable_path(results_dir)
    return provenance_markdown(prov).rstrip("\n").split("\n"), prov


def summary_lines(plan: Plan, population: Section, ident: Section) -> list[str]:
    """The report's opening: wins, ties and losses with the population and identification of
    unseen people, in sentences made from the sections' numbers."""
    rows = {(r["agent"], r["rule"]): r for r in population.data["summary"] if r["against"] == "baseline"}
    ctl = {(r["agent"], r["rule"]): r for r in population.data["summary"] if r["against"] == CONTROL}
    people = "people it has never seen" if plan.protocol == "train" else "the test-split people (in-sample here)"
    out = ["## Summary", ""]
    names = {"mesh": "MESH (Algorithm 2 as the paper writes it)", "mesh-bayes": "MESH-Bayes",
             "mesh-adapt": "MESH-adapt (docs/moe.md)"}
    for who in COMPARED:
        name = names.get(who, f"`{who}`")
        if (who, plan.action_rule) not in rows:
            continue
        a, b = rows[(who, plan.action_rule)], rows[(who, plan.other_rule)]
        same = all(r["diff"] == 0 and r["ci_low"] == r["ci_high"] == 0
                   for r in population.data["tables"][f"{plan.action_rule}/{who}"])
        out.append(f"* With {people}, {name} serves significantly more soups than the PPO_BC baseline in "
                   f"{a['wins']} of {a['wins'] + a['ties'] + a['loses']} (layout, position) cells, ties in {a['ties']} "
                   f"and serves significantly fewer in {a['loses']} (`{plan.action_rule}`, both agents; mean "
                   f"difference {a['mean_diff']:+.2f} soups per game); under `{plan.other_rule}`: {b['wins']} / "
                   f"{b['ties']} / {b['loses']} ({b['mean_diff']:+.2f})."
                   + (" It served exactly the baseline's soups with every member: it played as the baseline."
                      if same else ""))
        c = ctl[(who, plan.action_rule)]
        out.append(f"* Against the equal-compute control `{CONTROL}` (the baseline trained as long, with its own "
                   f"partner), {name} wins {c['wins']}, ties {c['ties']} and loses {c['loses']} of "
                   f"{c['wins'] + c['ties'] + c['loses']} cells ({c['holm_wins']} wins and {c['holm_loses']} losses "
                   f"after Holm; mean difference {c['mean_diff']:+.2f}).")
    unseen = ident.data["unseen"]
    layouts = list(unseen)
    for who in BELIEF_AGENTS:
        acc = [unseen[lay][who]["accuracy"]["30s"] for lay in layouts]
        above = sum(unseen[lay][who]["accuracy"]["30s"] > unseen[lay]["chance"] for lay in layouts)
        kap = [unseen[lay][who]["kappa"]["30s"] for lay in layouts]
        out.append(f"* `{who}` names the strategy label of {people} at 30 s in {np.mean(acc):.0%} of games on "
                   f"average ({min(acc):.0%}–{max(acc):.0%} by layout; Cohen's κ {np.nanmean(kap):.2f}, above 0.2 in "
                   f"{sum(k > 0.2 for k in kap)} layouts), above always naming the most common label "
                   f"in {above} of {len(layouts)} layouts.")
    out.append("")
    return out


def held_out_use(plan: Plan, summary: dict) -> tuple[list[str], list[str]]:
    """(agents, partners) of a finished run that played test-split partners, for the test ledger."""
    agents = [*AGENTS, *(a for a in BELIEF_AGENTS if a not in AGENTS), "mesh-complement", "strategy:<k>"]
    partners = ["h_population", plan.partner]
    truth = summary.get("ground_truth") or {}
    if truth.get("results"):
        agents += [a for a in ground_truth.evaluated_agents(truth["results"]) if a not in agents]
        partners.append("gt:test")
    return agents, partners


def run(plan: Plan, progress: Callable[[], None] | None = None) -> dict:
    """Every step in order; writes the report and its summary JSON; returns the summary."""
    started = time.time()
    plan.figures.mkdir(parents=True, exist_ok=True)
    data = step_data()
    strategies = step_strategies(plan)
    step_library(plan, strategies.data["results_dir"])
    with results_from(strategies.data["results_dir"]):
        population = step_population(plan, progress)
        proxy = step_proxy(plan, progress)
        experts = step_experts(plan, proxy)
        ident = step_identification(plan)
        cross = step_crossplay(plan)
        truth_lines, truth = matching.step_ground_truth(plan.layouts, plan.train_seeds, plan.truth_games)
        model_lines, models = matching.step_human_models(plan.layouts)
        verdict_lines = matching.people_verdicts(plan.layouts, population.data, ident.data["unseen"],
                                                        plan.action_rule, truth)
    prov_lines, prov = provenance_lines(plan, strategies.data["results_dir"],
                                        {"trials": data.data["trials"], "transitions": data.data["transitions"],
                                         "layouts": len(plan.layouts)})
    title = PROTOCOLS[plan.protocol][2]
    lines = [f"# MESH results — {title}", "", *prov_lines, "",
             f"_Every sentence below that states a finding is generated from the numbers by `mesh reproduce "
             f"--protocol {plan.protocol}`; the library was checked to match the strategies of section 3 before "
             "anything was evaluated._", ""]
    lines += summary_lines(plan, population, ident)
    lines += verdict_lines
    for sec in (population, data, strategies, proxy, experts, ident, cross):
        lines += sec.lines
    lines += model_lines + truth_lines
    lines += [f"_Generated by `mesh reproduce` in {time.time() - started:.0f} s._", ""]
    if plan.merge:  # its section of the one report (docs/results.md); every number is in its summary JSON
        document.write_section(plan.out, plan.protocol, lines)
    else:
        atomic_write_text(plan.out, "\n".join(lines))
    summary = {"protocol": plan.protocol, "partner": plan.partner, "games": plan.proxy_games,
               "population_games": plan.population_games, "truth_games": plan.truth_games,
               "seeds": plan.seeds, "train_seeds": list(plan.train_seeds),
               "action_rule": plan.action_rule, "provenance": prov, "population": population.data,
               **{k: v for k, v in proxy.data.items() if k != "frame"}, "experts": experts.data["experts"],
               "identification": ident.data, "crossplay": cross.data["crossplay"],
               "complement_vs_mesh": cross.data["complement_vs_mesh"], "ground_truth": truth, "human_models": models}
    atomic_write_text(plan.figures / f"summary_{plan.protocol}.json", json.dumps(summary, indent=1, default=float) + "\n")
    if plan.readme is not None and (plan.figures / "summary_train.json").exists():
        document.write_headline(plan.readme, document.committed_headline(plan.figures))
    return summary


def findings_from_summary(summary: dict) -> list[str]:
    """The report's summary and per-layout verdict sections, written again from a saved summary JSON (they
    read only its numbers): what :func:`run` writes there, without evaluating anything."""
    unseen = summary["identification"]["unseen"]
    plan = Plan(layouts=list(unseen), protocol=summary["protocol"], action_rule=summary["action_rule"])
    return (summary_lines(plan, Section(data=summary["population"]), Section(data=summary["identification"]))
            + matching.people_verdicts(plan.layouts, summary["population"], unseen, plan.action_rule,
                                       summary["ground_truth"]))


def refresh_findings(report: Path, figures: Path, protocol: str) -> None:
    """Rewrite the summary and verdict sub-sections of ``protocol``'s section of the one report ``report``
    from ``figures/summary_<protocol>.json`` (after the sentences' wording changed; evaluates nothing),
    every other line of the report kept as it is."""
    summary = json.loads((figures / f"summary_{protocol}.json").read_text())
    document.replace_parts(report, protocol, findings_from_summary(summary))
