"""``mesh reproduce``: data → strategies → train → evaluate, and the results report.

The first three stages run the project's own commands (``mesh data verify``, ``mesh strategies
fit``, ``mesh train``), which cache their artefacts, so a rerun only does what is missing. The
evaluation stage runs the experiments of :mod:`mesh.evaluate.experiments` and writes a Markdown
report with every table and figure and the commands that made them.
"""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import typer

from mesh.errors import MeshError

PROTOCOLS = {
    # protocol: (partner, default games per position, report title)
    "all": ("h_all", 25, "paper protocol: `all` library, human-(ALL) proxy partner"),
    "train": ("h_proxy", 100, "held-out protocol: `train` library, H_proxy partner (test split)"),
}


def _run(args: list[str]) -> str:
    cmd = [sys.executable, "-m", "mesh", *args]
    typer.echo(f"$ mesh {shlex.join(args)}", err=True)
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        raise MeshError(f"`mesh {shlex.join(args)}` failed with exit status {proc.returncode}.")
    return proc.stdout


def command(
    layout: list[str] = typer.Option(None, "--layout", help="A study layout (repeatable)."),
    all_layouts: bool = typer.Option(False, "--all", help="All 5 study layouts."),
    protocol: str = typer.Option("train", help="train (held-out, H_proxy partner) or all (the paper's)."),
    games: int | None = typer.Option(None, help="Games per position (default 100 for train, 25 for all)."),
    seeds: int = typer.Option(1, help="Evaluation seeds per condition."),
    train_seeds: int = typer.Option(1, "--train-seeds", min=1, help="PPO training seeds 0..N-1 of the baseline "
                                    "and of MESH's experts (each plays --games games per position)."),
    skip_train: bool = typer.Option(False, help="Use the library as it is; do not run `mesh train`."),
    out: Path = typer.Option(Path("docs/results.md"), help="The Markdown report to write."),
    figures: Path = typer.Option(Path("docs/figures/results"), help="Folder for the report's figures."),
) -> None:
    """Run the whole MESH pipeline for some layouts and write the results report."""
    from rich.console import Console
    from rich.progress import Progress

    from mesh.cli.outputs import check_output
    from mesh.env.layout import STUDY_LAYOUTS
    from mesh.evaluate import experiments, results
    from mesh.paths import atomic_write_text, cache_dir
    from mesh.strategy.artefacts import committed_results_dir

    if protocol not in PROTOCOLS:
        raise MeshError(f"unknown protocol '{protocol}'; use train or all.")
    layouts = list(STUDY_LAYOUTS) if all_layouts else list(layout or [])
    if not layouts:
        raise MeshError("name at least one --layout, or pass --all.")
    unknown = [x for x in layouts if x not in STUDY_LAYOUTS]
    if unknown:
        raise MeshError(f"unknown layout(s) {unknown}; the study layouts are {', '.join(STUDY_LAYOUTS)}.")
    check_output(out, "--out")
    check_output(figures, "--figures", kind="dir")
    partner, default_games, title = PROTOCOLS[protocol]
    games = games or default_games
    if skip_train:  # every policy the evaluation needs, before minutes of data checks and fits
        from mesh.agents.library import load

        for lay in layouts:
            for train_seed in range(train_seeds):
                for name in ("baseline", "mesh"):
                    load(name, lay, protocol=protocol, train_seed=train_seed)
    console = Console(stderr=True)
    started = time.time()
    lines = [f"# MESH results — {title}", ""]

    verify = json.loads(_run(["data", "verify", "--json"]))
    lines += ["## 1. Data", "", "`mesh data verify --json`: "
              f"{verify['matched']}/{verify['transitions']} transitions and {verify['reward_matched']} rewards "
              f"reproduced, {verify['serve_count_matches_score']}/{verify['trials']} serve counts match the score.",
              ""]
    strat_protocol = "all" if protocol == "all" else "train"
    fit: dict = {}
    commands = []
    # With --skip-train the library stays as it is, so the fit (deterministic) goes to the cache and
    # only feeds the report; otherwise it replaces the committed assignments the training reads.
    fit_out = cache_dir() / "reproduce" / "strategies" if skip_train else committed_results_dir()
    for lay in layouts:
        fit_args = ["strategies", "fit", "--layout", lay, "--protocol", strat_protocol, "--out",
                    str(fit_out), "--json"]
        commands.append(f"`mesh {shlex.join(fit_args)}`")
        fit.update(json.loads(_run(fit_args)))
    lines += ["## 2. Strategies", "", ", ".join(commands), "",
              "| layout | hidden states N | strategies K | silhouette | teams per strategy | stability ARI |",
              "|---|---|---|---|---|---|"]
    for lay, r in fit.items():
        lines.append(f"| {lay} | {r['n_hidden']} | {r['k']} | {r['silhouette']:.3f} | {r['sizes']} | "
                     f"{r['stability_ari']:.2f} |")
    lines.append("")
    if not skip_train:
        for lay in layouts:
            _run(["train", "--layout", lay, "--protocol", protocol,
                  *[a for s in range(train_seeds) for a in ("--ppo-seed", str(s))]])

    agents = ["mesh", "mesh-bayes", "baseline"]
    seed_list = list(range(seeds))
    tseeds = tuple(range(train_seeds))
    figures.mkdir(parents=True, exist_ok=True)
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("evaluating", total=len(layouts) * len(agents) * 2 * len(seed_list) * len(tseeds))
        df = experiments.compare(agents, partner, layouts, games, seed_list, protocol,
                                 progress=lambda: bar.advance(task), train_seeds=tseeds)
    tab = experiments.welch_table(df, "mesh", "baseline")
    bayes_tab = experiments.welch_table(df, "mesh-bayes", "baseline")
    df.to_csv(figures / f"per_game_{protocol}.csv.gz", index=False)
    summary = {"protocol": protocol, "partner": partner, "games": games, "seeds": seed_list,
               "train_seeds": list(tseeds), "mesh_vs_baseline": tab.to_dict("records"),
               "mesh_bayes_vs_baseline": bayes_tab.to_dict("records"), "identification": {}}
    fig7 = results.figure7(df, figures / f"figure7_{protocol}.png", title=title)
    flu = results.summary_table(df)
    lines += ["## 3. MESH versus the PPO_BC baseline", "",
              f"`mesh reproduce --protocol {protocol} --games {games} --seeds {seeds} --train-seeds {train_seeds}`: "
              f"{games} games per position per evaluation seed and per PPO training seed ({len(tseeds)}: "
              f"{list(tseeds)}), partner `{partner}`, 400-step games; soups per game (all seeds pooled), mean "
              "and SD, Welch's t-test.",
              "", results.markdown_table(tab), "", f"![Figure 7]({_rel(fig7, out)})", "",
              "Fluency (seconds, partner counted as the human; definition in docs/fluency.md):", "",
              results.markdown_table(flu[["layout", "agent", "agent_index", "soups_mean", "human_idle_s_mean",
                                          "robot_idle_s_mean", "concurrent_s_mean",
                                          "functional_delay_s_mean"]]), ""]
    lines += _verdict(tab, "MESH")
    lines += ["### A variant: MESH-Bayes", "",
              "`mesh-bayes` keeps MESH's experts and mixture but infers the strategy with strategy k's BC model "
              "`bc_<k>` as π^H_k and a discounted Bayesian posterior, w_k ∝ exp(Σ_j γ^(t−j) log π^H_k(a_j|s_j)), "
              "γ = 0.99 (§4 below shows why: it identifies the strategy far more often; docs/moe.md). Versus the "
              "baseline, same games:", "", results.markdown_table(bayes_tab), ""]
    lines += _verdict(bayes_tab, "MESH-Bayes")
    if len(tseeds) > 1:
        per_seed = (df.groupby(["layout", "agent_index", "agent", "train_seed"], sort=False)["soups"].mean()
                    .unstack("train_seed").reset_index())
        per_seed.columns = [c if isinstance(c, str) else f"seed {c}" for c in per_seed.columns]
        lines += ["Mean soups per PPO training seed (the spread between seeds next to the SD between games):", "",
                  results.markdown_table(per_seed), ""]
    # MESH can only be as good as its experts: each strategy policy with the same partner.
    from mesh.agents.moe import strategy_count

    rows = []
    for lay in layouts:
        for k in range(strategy_count(lay, protocol)):
            soups = [np.mean([experiments.per_game(f"strategy:{k}", partner, lay, games, 0, idx, protocol,
                                                   train_seed=ts)["soups"].mean() for ts in tseeds])
                     for idx in (0, 1)]
            rows.append(f"| {lay} | strategy:{k} | {soups[0]:.2f} | {soups[1]:.2f} |")
    lines += ["Each expert of the MoE with the same partner (soups per game, chef 1 / chef 2):", "",
              "| layout | policy | chef 1 | chef 2 |", "|---|---|---|---|", *rows, "",
              "Where MESH trails the baseline, compare these rows with the baseline's: the MoE mixes its "
              "experts and, with Algorithm 2's near-uniform weights, plays about as well as their average "
              "(docs/moe.md). The manifests in "
              f"`src/mesh/pretrained/{protocol}/<layout>/` give each policy's training steps.", ""]

    lines += ["## 4. Strategy identification and cross-play", "",
              "Against every `bc:<k>` partner (both positions): accuracy of the argmax belief at 30 s and 60 s. "
              "`mesh` is Algorithm 2 as written (π^H_k = the PPO policy k from the partner's seat, inverted "
              "mismatch, γ 0.9); `mesh-bc` swaps in `bc_<k>` as π^H_k (γ 0.99); `mesh-bayes` also uses the "
              "discounted likelihood. The last two columns are an offline check of what can be identified at "
              "all: after whole games (baseline agent), the summed log-likelihood of the partner's actions "
              "under each candidate human model (`mesh.evaluate.experiments.likelihood_identification`).", "",
              "| layout | K | mesh 30 s | mesh 60 s | mesh-bc 30 s | mesh-bc 60 s | mesh-bayes 30 s | mesh-bayes 60 s "
              "| whole game, bc_k models | whole game, strategy policies |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    idents: dict[str, dict[str, dict]] = {}
    for lay in layouts:
        idents[lay] = {ag: experiments.identification(lay, protocol, games=max(10, games // 4), train_seeds=tseeds,
                                                      agent=ag)
                       for ag in ("mesh", "mesh-bc", "mesh-bayes")}
        acc = [f"{idents[lay][ag]['accuracy'][c]:.2f}" for ag in ("mesh", "mesh-bc", "mesh-bayes")
               for c in ("30s", "60s")]
        offline = experiments.likelihood_identification(lay, protocol, games=max(10, games // 4))
        acc += [f"{offline['accuracy']['bc']:.2f}", f"{offline['accuracy']['policy']:.2f}"]
        lines.append(f"| {lay} | {idents[lay]['mesh']['k']} | " + " | ".join(acc) + " |")
        summary["identification"][lay] = {ag: {key: r[key] for key in ("accuracy", "confusion", "time_to_identify_s",
                                                                      "gamma")}
                                          for ag, r in idents[lay].items()}
        summary["identification"][lay]["whole_game_likelihood"] = offline
    lines.append("")
    for lay in layouts:
        ident, bayes = idents[lay]["mesh"], idents[lay]["mesh-bayes"]
        bfig = results.belief_figure(ident, figures / f"beliefs_{protocol}_{lay}.png")
        bbfig = results.belief_figure(bayes, figures / f"beliefs_bayes_{protocol}_{lay}.png")
        cp = experiments.crossplay(lay, protocol, games=max(10, games // 4))
        experiments.save_crossplay(cp)
        cfig = results.matrix_figure(cp["soups_mean"], figures / f"crossplay_{protocol}_{lay}.png",
                                     f"{lay}: soups of strategy:i with bc:j", "partner bc:j", "policy strategy:i")
        comp = experiments.compare(["mesh-complement", "mesh"], partner, [lay], games, seed_list, protocol,
                                   train_seeds=tseeds)
        ctab = experiments.welch_table(comp, "mesh-complement", "mesh")
        summary.setdefault("complement_vs_mesh", []).extend(ctab.to_dict("records"))
        lines += [f"### {lay}", "",
                  f"MESH: time to first identification (s) per strategy "
                  f"{[None if t is None else round(t, 2) for t in ident['time_to_identify_s']]}, confusion at 60 s "
                  f"(rows: true strategy, columns: argmax belief) {ident['confusion']['60s']}; MESH-Bayes: "
                  f"{[None if t is None else round(t, 2) for t in bayes['time_to_identify_s']]}, "
                  f"{bayes['confusion']['60s']}.", "",
                  f"![beliefs]({_rel(bfig, out)}) ![beliefs, MESH-Bayes]({_rel(bbfig, out)}) "
                  f"![cross-play]({_rel(cfig, out)})", "",
                  f"Cross-play response (best policy per partner strategy; training seed 0): {cp['response']}; "
                  f"matched policy is best for {sum(cp['matched_is_best'])} of {cp['k']} strategies.", "",
                  "MESH-complement versus MESH:", "", results.markdown_table(ctab), ""]
    atomic_write_text(figures / f"summary_{protocol}.json", json.dumps(summary, indent=1, default=float) + "\n")
    lines += [f"_Generated by `mesh reproduce` in {time.time() - started:.0f} s._", ""]
    atomic_write_text(out, "\n".join(lines))
    typer.echo(f"wrote {out}")


def _verdict(tab, who: str) -> list[str]:
    """Plain sentences: where ``who`` serves fewer soups than the baseline, and where that is significant."""
    worse = tab[tab["diff"] < 0]
    if not len(worse):
        return [f"{who} serves at least as many soups as the baseline in every layout and position.", ""]
    cells = ", ".join(f"{r.layout} (chef {r.agent_index + 1})" for r in worse.itertuples())
    sig = [f"{r.layout} (chef {r.agent_index + 1})" for r in worse.itertuples() if r.p < 0.05]
    better = tab[(tab["diff"] > 0) & (tab["p"] < 0.05)]
    out = f"{who} serves fewer soups than the baseline in: {cells}"
    out += f"; significantly (Welch p < 0.05) in: {', '.join(sig)}." if sig else "; in none of them significantly (Welch p < 0.05)."
    if len(better):
        out += " Significantly more in: " + ", ".join(f"{r.layout} (chef {r.agent_index + 1})"
                                                       for r in better.itertuples()) + "."
    return [out, ""]


def _rel(path: Path, report: Path) -> str:
    try:
        return str(path.resolve().relative_to(report.resolve().parent))
    except ValueError:
        return str(path)
