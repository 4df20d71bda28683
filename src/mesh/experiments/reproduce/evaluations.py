"""The evaluation steps of the reproduce experiment: the held-out population, paired (4), the proxy partner (5),
the experts (6), strategy identification (7) and cross-play (8); every finding sentence is written
here from the numbers."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from mesh.agents.moe import strategy_count
from mesh.evaluate import experiments, results
from mesh.evaluate.experiments import paired_verdict
from mesh.evaluate.significance import cohen_kappa, seed_spread, with_holm
from mesh.experiments.ground_truth.evaluation import comparison_table
from mesh.experiments.reproduce.plan import (
    AGENTS,
    BELIEF_AGENTS,
    COMPARED,
    CONTROL,
    PROTOCOLS,
    TITLES,
    Plan,
    Section,
    _rel,
    _table,
    cell,
)


def population_games(plan: Plan, rule: str, progress: Callable[[], None] | None = None) -> pd.DataFrame:
    """Every agent of :data:`AGENTS` with every population member, both positions, all seeds."""
    return experiments.compare(list(AGENTS), "h_population", plan.layouts, plan.population_games, plan.seeds,
                               plan.protocol, progress=progress, train_seeds=plan.train_seeds, action_rule=rule)


def _paired_sentences(tab: pd.DataFrame, who: str, against: str, rule: str) -> list[str]:
    verdicts = {v: [cell(r.layout, r.agent_index) for r in tab.itertuples() if paired_verdict(r._asdict()) == v]
                for v in ("wins", "ties", "loses")}
    n = len(tab)
    out = [f"Under `{rule}`, {who} serves significantly more soups than {against} (paired 95% CI above 0) in "
           f"{len(verdicts['wins'])} of {n} cells"
           + (f": {', '.join(verdicts['wins'])}" if verdicts["wins"] else "")
           + f"; it ties (CI across 0) in {len(verdicts['ties'])}"
           + f"; it serves significantly fewer in {len(verdicts['loses'])}"
           + (f": {', '.join(verdicts['loses'])}." if verdicts["loses"] else ".")]
    if n:
        best = tab.loc[tab["diff"].idxmax()]
        worst = tab.loc[tab["diff"].idxmin()]
        out[0] += (f" The largest mean difference is {best['diff']:+.2f} soups per game in "
                   f"{cell(best['layout'], best['agent_index'])}, the smallest {worst['diff']:+.2f} in "
                   f"{cell(worst['layout'], worst['agent_index'])}.")
    return out


def step_population(plan: Plan, progress: Callable[[], None] | None = None) -> Section:
    """MESH, MESH-Bayes and the baseline with the held-out population, under both action rules."""
    frames, tables, control = {}, {}, {}
    for rule in (plan.action_rule, plan.other_rule):
        frames[rule] = population_games(plan, rule, progress)
        for who in COMPARED:
            tables[(rule, who)] = with_holm(experiments.paired_population_table(frames[rule], who, "baseline"))
        for who in (*COMPARED, "baseline"):
            control[(rule, who)] = _with_spread(frames[rule], who, CONTROL)
    main = tables[(plan.action_rule, "mesh")]
    show = ["layout", "agent_index", "members", "games_per_member", "mesh_mean", "baseline_mean", "diff", "ci_low",
            "ci_high", "p", "p_holm", "verdict_holm", "members_better", "members_worse"]
    in_sample = plan.protocol == "all"
    who_sees = ("The `all` library was trained on every team, these people included, so for this protocol "
                "the population is not held out." if in_sample else
                "No model of the library was fitted on these people: the `train` library, its strategies and "
                "its BC models come from the train split only.")
    heading = ("MESH with the test-split people (in-sample for this library), paired" if in_sample else
               "MESH with people it has never seen: the held-out population, paired")
    lines = [f"## 1. {heading}", "",
             f"Partner `h_population`: one BC model per test-split chef (trial, player), fine-tuned from the train "
             f"split's `bc_all` on that chef's own actions (docs/policies.md). {who_sees} Every member plays "
             f"{plan.population_games} games per position with each agent and each of the {len(plan.train_seeds)} "
             f"PPO training seeds {list(plan.train_seeds)} (the same seeds for every agent), so each member gives one "
             "paired difference per cell: its mean soups with the agent minus its mean with the baseline. Mean "
             "difference over members, its 95% t confidence interval and the paired t-test p over members. "
             f"Every learned agent acts under the action rule `{plan.action_rule}`; partners sample.", "",
             f"`mesh evaluate --agent mesh --partner h_population --all --games {plan.population_games} "
             + " ".join(f"--train-seed {s}" for s in plan.train_seeds) + f" --action-rule {plan.action_rule} "
             f"--protocol {plan.protocol} --json` (and `--agent baseline`) gives the per-member means.", "",
             f"### MESH versus the baseline, `{plan.action_rule}`", "", _table(main[show]), ""]
    lines += _paired_sentences(main, "MESH", "the baseline", plan.action_rule) + [""]
    for who in COMPARED[1:]:
        lines += [f"### {TITLES.get(who, who)} versus the baseline, same games", "",
                  _table(tables[(plan.action_rule, who)][[c.replace("mesh_", f"{who}_") for c in show]]), ""]
        lines += _paired_sentences(tables[(plan.action_rule, who)], TITLES.get(who, who), "the baseline",
                                   plan.action_rule) + [""]
    lines += control_lines(plan, control)
    lines += ["### Both action rules", "",
              "| agent | against | rule | cells won | cells tied | cells lost | Holm won | Holm lost | "
              "mean difference over the cells |", "|---|---|---|---|---|---|---|---|---|"]
    summary = []
    for rule in (plan.action_rule, plan.other_rule):
        for ref, tabs in (("baseline", tables), (CONTROL, control)):
            for who in COMPARED:
                tab = tabs[(rule, who)]
                v = [experiments.paired_verdict(r._asdict()) for r in tab.itertuples()]
                row = {"agent": who, "against": ref, "rule": rule, "wins": v.count("wins"), "ties": v.count("ties"),
                       "loses": v.count("loses"), "holm_wins": int((tab["verdict_holm"] == "wins").sum()),
                       "holm_loses": int((tab["verdict_holm"] == "loses").sum()), "mean_diff": float(tab["diff"].mean())}
                summary.append(row)
                lines.append(f"| {who} | {ref} | {rule} | {row['wins']} | {row['ties']} | {row['loses']} | "
                             f"{row['holm_wins']} | {row['holm_loses']} | {row['mean_diff']:+.2f} |")
    means = {rule: frames[rule].groupby("agent")["soups"].mean() for rule in frames}
    lines += ["", "Mean soups per game over all cells: " + "; ".join(
        f"`{rule}`: " + ", ".join(f"{a} {means[rule][a]:.2f}" for a in AGENTS) for rule in frames) + ".", ""]
    other = tables[(plan.other_rule, "mesh")]
    lines += _paired_sentences(other, "MESH", "the baseline", plan.other_rule) + [""]
    data = {"summary": summary, "tables": {f"{rule}/{who}": t.to_dict("records") for (rule, who), t in tables.items()},
            "control": {f"{rule}/{who}": t.to_dict("records") for (rule, who), t in control.items()}}
    for rule, df in frames.items():
        plan.figures.mkdir(parents=True, exist_ok=True)
        df.to_csv(plan.figures / f"per_game_population_{plan.protocol}_{rule}.csv.gz", index=False)
    return Section(lines, data)


def _with_spread(frame: pd.DataFrame, a: str, b: str) -> pd.DataFrame:
    """The paired table of ``a`` against ``b`` with Holm over its cells and the per-seed differences."""
    tab = with_holm(experiments.paired_population_table(frame, a, b))
    spread = seed_spread(frame, a, b)
    if tab.empty or spread.empty:
        return tab
    return tab.merge(spread[["layout", "agent_index", "seed_diffs"]], on=["layout", "agent_index"], how="left")


def control_lines(plan: Plan, control: dict) -> list[str]:
    """Every agent against the equal-compute control, Holm-corrected, with the spread over seeds."""
    rule = plan.action_rule
    lines = [f"### Against the equal-compute control `{CONTROL}`, `{rule}`", "",
             f"`{CONTROL}` is the baseline fine-tuned with `popgen`'s exact recipe (1M steps, the same training seeds "
             "and hyperparameters; `mesh run popgen --control`) but with the baseline's own "
             "partner `bc_all`: an agent that trained beyond the baseline is measured against it, so that extra "
             "training is not read as adaptation. Verdicts: paired t-test over members, uncorrected and Holm-corrected "
             "over the cells; the last column gives the mean paired difference of each PPO training seed.", ""]
    for who in (*COMPARED, "baseline"):
        tab = control[(rule, who)]
        rows = tab.to_dict("records")
        wins = [cell(r["layout"], r["agent_index"]) for r in rows if r["verdict_holm"] == "wins"]
        loses = [cell(r["layout"], r["agent_index"]) for r in rows if r["verdict_holm"] == "loses"]
        lines += [f"#### {TITLES.get(who, who)} versus `{CONTROL}`", "", *comparison_table(rows, who, CONTROL), "",
                  f"{TITLES.get(who, who)} serves more soups than the equal-compute control in "
                  f"{sum(r['verdict'] == 'wins' for r in rows)} of {len(rows)} cells uncorrected and {len(wins)} after "
                  f"Holm" + (f" ({', '.join(wins)})" if wins else "") + f"; fewer in "
                  f"{sum(r['verdict'] == 'loses' for r in rows)} uncorrected and {len(loses)} after Holm"
                  + (f" ({', '.join(loses)})" if loses else "")
                  + (f"; mean difference {tab['diff'].mean():+.2f} soups per game." if len(tab) else "."), ""]
    return lines


def step_proxy(plan: Plan, progress: Callable[[], None] | None = None) -> Section:
    """MESH, MESH-Bayes and the baseline with the proxy partner (h_proxy or h_all), both rules."""
    partner = plan.partner
    frames = {rule: experiments.compare(list(AGENTS), partner, plan.layouts, plan.proxy_games, plan.seeds,
                                        plan.protocol, progress=progress, train_seeds=plan.train_seeds,
                                        action_rule=rule)
              for rule in (plan.action_rule, plan.other_rule)}
    df = frames[plan.action_rule]
    tab = experiments.welch_table(df, "mesh", "baseline")
    bayes = experiments.welch_table(df, "mesh-bayes", "baseline")
    adapt = experiments.welch_table(df, "mesh-adapt", "baseline")
    other = experiments.welch_table(frames[plan.other_rule], "mesh", "baseline")
    df.to_csv(plan.figures / f"per_game_{plan.protocol}.csv.gz", index=False)
    fig7 = results.figure7(df, plan.figures / f"figure7_{plan.protocol}.png", title=PROTOCOLS[plan.protocol][2])
    flu = results.summary_table(df)
    who = ("`h_proxy`: one BC model of all test-split people together (an average person)" if partner == "h_proxy"
           else "`h_all`: one BC model of every team (the paper's human-(ALL) proxy), in-sample for this library")
    lines = [f"## 4. With one average partner: {partner}", "",
             f"Partner {who}. {plan.proxy_games} games per position per PPO training seed "
             f"({len(plan.train_seeds)}), action rule `{plan.action_rule}`, soups per game, mean and SD over games, "
             "Welch's t-test.", "", _table(tab), "", f"![Figure 7]({_rel(fig7, plan.out)})", ""]
    lines += _welch_sentences(tab, "MESH", plan.action_rule)
    lines += ["MESH-Bayes versus the baseline, same games:", "", _table(bayes), ""]
    lines += _welch_sentences(bayes, "MESH-Bayes", plan.action_rule)
    lines += ["MESH-adapt versus the baseline, same games:", "", _table(adapt), ""]
    lines += _welch_sentences(adapt, "MESH-adapt", plan.action_rule)
    lines += [f"Under `{plan.other_rule}` (both agents):", "", _table(other), ""]
    lines += _welch_sentences(other, "MESH", plan.other_rule)
    lines += ["Fluency (seconds, partner counted as the human; docs/fluency.md):", "",
              _table(flu[["layout", "agent", "agent_index", "soups_mean", "human_idle_s_mean", "robot_idle_s_mean",
                          "concurrent_s_mean", "functional_delay_s_mean"]]), ""]
    if len(plan.train_seeds) > 1:
        per_seed = (df.groupby(["layout", "agent_index", "agent", "train_seed"], sort=False)["soups"].mean()
                    .unstack("train_seed").reset_index())
        per_seed.columns = [c if isinstance(c, str) else f"seed {c}" for c in per_seed.columns]
        lines += ["Mean soups per PPO training seed:", "", _table(per_seed), ""]
    return Section(lines, {"mesh_vs_baseline": tab.to_dict("records"), "mesh_bayes_vs_baseline": bayes.to_dict("records"),
                           "mesh_adapt_vs_baseline": adapt.to_dict("records"),
                           f"mesh_vs_baseline_{plan.other_rule}": other.to_dict("records"), "frame": df})


def _welch_sentences(tab: pd.DataFrame, who: str, rule: str) -> list[str]:
    worse = [cell(r.layout, r.agent_index) for r in tab.itertuples() if r.diff < 0 and r.p < 0.05]
    better = [cell(r.layout, r.agent_index) for r in tab.itertuples() if r.diff > 0 and r.p < 0.05]
    ties = len(tab) - len(worse) - len(better)
    return [f"Under `{rule}`, {who} serves significantly more soups than the baseline (Welch p < 0.05) in "
            f"{len(better)} of {len(tab)} cells" + (f" ({', '.join(better)})" if better else "")
            + f", significantly fewer in {len(worse)}" + (f" ({', '.join(worse)})" if worse else "")
            + f", and neither in {ties}.", ""]


def step_experts(plan: Plan, proxy: Section) -> Section:
    """Each expert of the MoE with the proxy partner, beside MESH and the baseline."""
    df = proxy.data["frame"]
    rows, data = [], []
    for lay in plan.layouts:
        for idx in (0, 1):
            mesh = df[(df.layout == lay) & (df.agent_index == idx) & (df.agent == "mesh")]["soups"].mean()
            base = df[(df.layout == lay) & (df.agent_index == idx) & (df.agent == "baseline")]["soups"].mean()
            experts = [float(np.mean([experiments.per_game(f"strategy:{k}", plan.partner, lay, plan.proxy_games, 0, idx,
                                                             plan.protocol, train_seed=ts,
                                                             action_rule=plan.action_rule)["soups"].mean()
                                      for ts in plan.train_seeds]))
                       for k in range(strategy_count(lay, plan.protocol))]
            data.append({"layout": lay, "agent_index": idx, "experts": experts, "mesh": float(mesh),
                         "baseline": float(base)})
            rows.append(f"| {cell(lay, idx)} | " + ", ".join(f"{e:.2f}" for e in experts)
                        + f" | {max(experts):.2f} | {mesh:.2f} | {base:.2f} |")
    above_best = [cell(d["layout"], d["agent_index"]) for d in data if d["mesh"] > max(d["experts"])]
    below_all = [cell(d["layout"], d["agent_index"]) for d in data if d["baseline"] > max(d["experts"])]
    lines = [f"## 5. MESH and its experts (partner {plan.partner}, `{plan.action_rule}`)", "",
             "| cell | strategy:0..K−1 | best expert | MESH | baseline |", "|---|---|---|---|---|", *rows, "",
             f"MESH serves more soups than its best single expert in {len(above_best)} of {len(data)} cells"
             + (f" ({', '.join(above_best)})" if above_best else "")
             + f"; the baseline beats every expert in {len(below_all)}"
             + (f" ({', '.join(below_all)})" if below_all else "") + ".", ""]
    return Section(lines, {"experts": data})


def step_identification(plan: Plan) -> Section:
    """Belief accuracy against unseen people (held-out labels), then the in-sample check against
    the agent's own human models, then the offline whole-game likelihood check."""
    games = max(5, plan.population_games // 4)
    in_games = max(10, plan.proxy_games // 4)
    lines = ["## 6. Does MESH recognise a person's strategy?", "",
             "### People it has never seen" if plan.protocol == "train" else "### The population (in-sample here)", "",
             "Each MoE variant plays every member of `h_population` (" f"{games} games per member, position and "
             "training seed); its argmax belief at 30 s and 60 s is compared with the strategy label of the member's "
             "team: under `train` the label the fitted recogniser gives that unseen team (`mesh strategies assign "
             "--split test`), under `all` the team's own cluster. Chance is the share of the largest label; Cohen's "
             "κ (in brackets) is agreement beyond chance, 0 for always naming one label.", "",
             "| layout | K | members | largest label share | " + " | ".join(f"{a} 30 s | {a} 60 s" for a in BELIEF_AGENTS)
             + " |", "|---|---|---|---|" + "---|---|" * len(BELIEF_AGENTS)]
    unseen: dict = {}
    for lay in plan.layouts:
        res = {a: experiments.population_identification(lay, plan.protocol, games=games, train_seeds=plan.train_seeds,
                                                         agent=a, action_rule=plan.action_rule)
               for a in BELIEF_AGENTS}
        unseen[lay] = {a: {**{k: r[k] for k in ("accuracy", "confusion", "members", "label_counts",
                                                 "unlabelled_members", "labels_in_sample", "gamma")},
                           "kappa": {c: cohen_kappa(m) for c, m in r["confusion"].items()}} for a, r in res.items()}
        first = res["mesh"]
        share = max(first["label_counts"]) / max(1, sum(first["label_counts"]))
        lines.append(f"| {lay} | {first['k']} | {first['members']} | {share:.2f} | "
                     + " | ".join(f"{res[a]['accuracy']['30s']:.2f} (κ {unseen[lay][a]['kappa']['30s']:.2f}) | "
                                  f"{res[a]['accuracy']['60s']:.2f} (κ {unseen[lay][a]['kappa']['60s']:.2f})"
                                  for a in BELIEF_AGENTS) + " |")
        unseen[lay]["chance"] = share
    best = {a: float(np.mean([unseen[lay][a]["accuracy"]["30s"] for lay in plan.layouts])) for a in BELIEF_AGENTS}
    above = {a: [lay for lay in plan.layouts if unseen[lay][a]["accuracy"]["30s"] > unseen[lay]["chance"]]
             for a in BELIEF_AGENTS}
    lines += ["", "Mean accuracy at 30 s over the layouts: " + ", ".join(f"{a} {best[a]:.2f}" for a in BELIEF_AGENTS)
              + ". Above the largest-label share at 30 s: " + "; ".join(
                  f"{a} in {len(above[a])} of {len(plan.layouts)} layouts" for a in BELIEF_AGENTS) + ".", ""]
    lines += ["### In-sample: the agent's own human models as partners", "",
              "Against every `bc:<k>` partner: `mesh-bc` and `mesh-bayes` use these very networks as their human "
              "models π^H_k, so their figures measure self-recognition, not recognition of people; `mesh` uses the "
              "PPO policies instead. The last two columns: after whole games, the summed log-likelihood of the "
              "partner's actions under each candidate model.", "",
              "| layout | K | " + " | ".join(f"{a} 30 s | {a} 60 s" for a in BELIEF_AGENTS)
              + " | whole game, bc_k | whole game, strategy policies |",
              "|---|---|" + "---|---|" * len(BELIEF_AGENTS) + "---|---|"]
    insample: dict = {}
    for lay in plan.layouts:
        res = {a: experiments.identification(lay, plan.protocol, games=in_games, train_seeds=plan.train_seeds,
                                             agent=a) for a in BELIEF_AGENTS}
        offline = experiments.likelihood_identification(lay, plan.protocol, games=in_games)
        insample[lay] = {a: {k: r[k] for k in ("accuracy", "confusion", "time_to_identify_s", "gamma")}
                         for a, r in res.items()}
        insample[lay]["whole_game_likelihood"] = offline
        lines.append(f"| {lay} | {res['mesh']['k']} | " + " | ".join(
            f"{res[a]['accuracy']['30s']:.2f} | {res[a]['accuracy']['60s']:.2f}" for a in BELIEF_AGENTS)
            + f" | {offline['accuracy']['bc']:.2f} | {offline['accuracy']['policy']:.2f} |")
    gap = {a: float(np.mean([insample[lay][a]["accuracy"]["30s"] - unseen[lay][a]["accuracy"]["30s"]
                             for lay in plan.layouts])) for a in BELIEF_AGENTS}
    lines += ["", "In-sample minus unseen accuracy at 30 s, mean over layouts: "
              + ", ".join(f"{a} {gap[a]:+.2f}" for a in BELIEF_AGENTS) + ".", ""]
    return Section(lines, {"unseen": unseen, "in_sample": insample})


def step_crossplay(plan: Plan) -> Section:
    """Every strategy policy with every strategy's BC partner; MESH-complement versus MESH."""
    games = max(10, plan.proxy_games // 4)
    lines = ["## 7. Cross-play: is the matched policy the best response?", ""]
    data: dict = {"crossplay": {}, "complement_vs_mesh": []}
    matched = 0
    total = 0
    for lay in plan.layouts:
        cp = experiments.crossplay(lay, plan.protocol, games=games)
        experiments.save_crossplay(cp)
        data["crossplay"][lay] = cp
        matched += sum(cp["matched_is_best"])
        total += cp["k"]
        cfig = results.matrix_figure(cp["soups_mean"], plan.figures / f"crossplay_{plan.protocol}_{lay}.png",
                                     f"{lay}: soups of strategy:i with bc:j", "partner bc:j", "policy strategy:i")
        comp = experiments.compare(["mesh-complement", "mesh"], plan.partner, [lay], plan.proxy_games, plan.seeds,
                                   plan.protocol, train_seeds=plan.train_seeds, action_rule=plan.action_rule)
        ctab = experiments.welch_table(comp, "mesh-complement", "mesh")
        data["complement_vs_mesh"].extend(ctab.to_dict("records"))
        lines += [f"### {lay}", "", f"![cross-play]({_rel(cfig, plan.out)})", "",
                  f"Best policy per partner strategy (training seed 0): {cp['response']}; the matched policy is best "
                  f"for {sum(cp['matched_is_best'])} of {cp['k']} strategies.", "",
                  "MESH-complement versus MESH:", "", _table(ctab), ""]
    lines += [f"Over all layouts the matched policy is the best response for {matched} of {total} strategies.", ""]
    return Section(lines, data)
