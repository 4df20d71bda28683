"""The first steps of the reproduce experiment: the trials (1), the strategies (2) and the check that the
policy library was trained on those strategies (3)."""

from __future__ import annotations

import json
import shlex

from mesh.errors import MeshError
from mesh.experiments.reproduce.plan import Plan, Section, _mesh
from mesh.learn.jobs import is_done
from mesh.learn.pipeline import PipelineConfig, bc_job, irl_job, population_job, ppo_jobs
from mesh.paths import cache_dir
from mesh.strategy.artefacts import committed_results_dir, load_result, results_from


def step_data() -> Section:
    """Replay every recorded transition of the 2019 trials."""
    v = json.loads(_mesh(["data", "verify", "--json"]))
    return Section(["## 2. Data", "", "`mesh data verify --json`: "
                    f"{v['matched']}/{v['transitions']} transitions and {v['reward_matched']} rewards reproduced, "
                    f"{v['serve_count_matches_score']}/{v['trials']} serve counts match the score.", ""], v)


def step_strategies(plan: Plan) -> Section:
    """Refit the strategies into the cache and compare them with the committed ones the library
    was trained from; the section's ``data["results_dir"]`` is the folder training must read."""
    out = cache_dir() / "reproduce" / "strategies"
    fit: dict = {}
    changed: list[str] = []
    commands = []
    for lay in plan.layouts:
        args = ["strategies", "fit", "--layout", lay, "--protocol", plan.protocol, "--out", str(out), "--json"]
        commands.append(f"`mesh {shlex.join(args[:-3])} --out $MESH_CACHE/reproduce/strategies --json`")
        fit.update(json.loads(_mesh(args)))
        fresh = load_result(lay, plan.protocol, out)
        committed = load_result(lay, plan.protocol, committed_results_dir())
        if (fresh["assignments"] != committed["assignments"]
                or fresh.get("holdout_assignments") != committed.get("holdout_assignments")):
            changed.append(lay)
    if changed and plan.skip_train:
        raise MeshError(f"the refitted strategies of {', '.join(changed)} differ from the committed ones the "
                        "library was trained on; run `mesh reproduce` without --skip-train.")
    lines = ["## 3. Strategies", "", ", ".join(commands), "",
             "| layout | hidden states N | strategies K | silhouette | teams per strategy | stability ARI |",
             "|---|---|---|---|---|---|"]
    for lay, r in fit.items():
        lines.append(f"| {lay} | {r['n_hidden']} | {r['k']} | {r['silhouette']:.3f} | {r['sizes']} | "
                     f"{r['stability_ari']:.2f} |")
    same = [lay for lay in plan.layouts if lay not in changed]
    lines += ["", (f"The refit equals the committed result (assignments and held-out labels) in "
                   f"{len(same)} of {len(plan.layouts)} layouts"
                   + (f"; it differs in {', '.join(changed)}, so the library is retrained on the new clusters"
                      " (cache) before anything is evaluated." if changed else ".")), ""]
    return Section(lines, {"fit": fit, "changed": changed,
                           "results_dir": str(out if changed else committed_results_dir())})


def library_mismatches(plan: Plan) -> list[str]:
    """Library jobs that are not done for the strategies in force (empty: the library matches)."""
    due = []
    for lay in plan.layouts:
        cfg = PipelineConfig(layouts=[lay], protocol=plan.protocol, ppo_seeds=list(plan.train_seeds))
        jobs = [bc_job(cfg, lay), irl_job(cfg, lay), *ppo_jobs(cfg, lay)]
        if plan.protocol == "train":
            jobs.append(population_job(cfg, lay))
        due += [j.label for j in jobs if j is not None and not is_done(j)]
    return due


def step_library(plan: Plan, results_dir: str) -> Section:
    """Train what is missing (unless ``skip_train``), then check that every job of the library is
    done for the strategies the report uses."""
    env = {"MESH_STRATEGY_RESULTS": results_dir}
    if not plan.skip_train:
        for lay in plan.layouts:
            _mesh(["train", "--layout", lay, "--protocol", plan.protocol, "--no-progress",
                   *[a for s in plan.train_seeds for a in ("--ppo-seed", str(s))]], env=env)
    with results_from(results_dir):
        due = library_mismatches(plan)
    if due:
        raise MeshError(f"the library does not match the strategies of this report ({len(due)} job(s) not done, "
                        f"e.g. {due[0]}); run `mesh reproduce` without --skip-train.")
    return Section([], {"jobs_checked": True})
