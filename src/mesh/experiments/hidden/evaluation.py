"""Evaluate the hidden-order testbed: cross-play, MESH from data against every control, reveal times.

``mesh run hidden-eval`` plays, per kitchen, every cook below with the signalling partners of one
split (``test`` by default: 10 held-out styles per kitchen, 5 of each class) for ``--games`` games
per partner and PPO training seed 0, 1, 2 (:func:`mesh.experiments.hidden.play.play_cell`: the same
games, orders and partner streams for every cook):

* the responses ``hidden_br:0`` / ``hidden_br:1``, read per game as *matched* (the partner's class)
  and *wrong* (the other);
* the single policies: ``hidden_generalist`` and ``hidden_history`` (each with as many PPO steps as
  both responses together);
* over the responses: ``hidden-adapt`` (the label-given belief), ``hidden-permuted``, MESH from data
  (``hidden-mesh``, its strategies and human models found in team data) and ``hidden-mesh-permuted``;
* the oracle, told the partner's class at step 0, 50, 100, 200 or 400 (``oracle@t``);
* the scripted cooks (what the mechanics allow: ``signal-cook:matched:c``, ``coin``, ``onion``,
  ``adaptive``, ``permuted``);
* and a partner that swaps its convention at step 200 (``switch:<cook>``) for the adaptive cooks,
  the single policies and the oracle.

Comparisons are paired by (training seed, partner): the mean soups of its games, a paired t-test over
those units, Holm over every comparison of every kitchen (:func:`mesh.evaluate.significance.with_holm`).
Identification is the share of games whose belief names the partner's class at each checkpoint, with
Cohen's κ. The test split must be frozen in the project's test ledger first (``--freeze``), and
every evaluation of it appends its line there. The report and the figure are written by
:mod:`mesh.experiments.hidden.report` from the JSON, so ``--from-json`` rebuilds them without playing.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from mesh.agents.registry import make_agent
from mesh.errors import MeshError
from mesh.evaluate import test_ledger
from mesh.evaluate.significance import cohen_kappa, with_holm
from mesh.experiments import ConfigError, command_line
from mesh.experiments.hidden import report
from mesh.experiments.hidden.agents import SPLITS, SWITCH_AT, BeliefCook, experts
from mesh.experiments.hidden.family import FAMILIES, LAYOUTS, Family, family, family_of
from mesh.experiments.hidden.models import load_models
from mesh.experiments.hidden.play import Cell, play_cell, step_cost
from mesh.experiments.hidden.report import (  # one list of cooks for playing and reporting
    REVEALS,
    SCRIPTED,
    SWITCHED,
    mean_soups,
)
from mesh.experiments.hidden.train import BASE, BR, FROM_SCRATCH, GENERALIST, HISTORY
from mesh.paths import atomic_write_text, portable_path, repo_root
from mesh.policies import artifacts

RESPONSES = ("hidden_br:0", "hidden_br:1")
SINGLES = (GENERALIST, HISTORY)
ADAPTIVE = ("hidden-adapt", "hidden-permuted", "hidden-mesh", "hidden-mesh-permuted")
ORACLES = tuple(f"oracle@{t}" for t in REVEALS)
BELIEF_AGENTS = ("hidden-adapt", "hidden-mesh")  # and the family's scripted adaptive cook
COST_AGENTS = ("hidden-adapt", "hidden-permuted", "hidden-mesh", "hidden-mesh-permuted", HISTORY)
RECIPE_CHECKS = {  # benchmarks/hidden_recipe.py --family F: each family's responses' recipe, chosen on validation
    "signal": Path("benchmarks") / "results" / "hidden_recipe_validation.json",
    "handover": Path("benchmarks") / "results" / "hidden_handover_recipe_validation.json",
}
N_CLASSES = 2  # every family has two mirror-image classes
QUARTER = 100  # a quarter of the 400-step game: the identification goal's checkpoint


def portable_command(command: str) -> str:
    """``command`` with every absolute path written as a report may show it (:func:`mesh.paths.portable_path`);
    one outside the checkout, the cache and the home folder as ``SCRATCH/<name>``."""
    def one(m: re.Match) -> str:
        p = portable_path(m.group(0))
        return f"SCRATCH/{Path(p).name}" if p.startswith("/") else p
    return re.sub(r"(?<![^\s=])/[^\s]+", one, command)


def split_fingerprint(split: str = "test", fam: Family | None = None) -> dict:
    """The styles of ``split`` of a family (default ``signal``) and their SHA-256: what the freeze line records."""
    styles = [s.to_dict() for s in (fam or FAMILIES["signal"]).styles_of(split)]
    digest = hashlib.sha256(json.dumps(styles, sort_keys=True).encode()).hexdigest()
    return {"split": split, "styles": [s["name"] for s in styles], "sha256": digest}


def frozen(ledger: list[dict], split: str = "test", fam: Family | None = None) -> bool:
    """Whether ``ledger`` holds a freeze line of ``split`` with today's styles (of a family, default ``signal``)."""
    want = split_fingerprint(split, fam)["sha256"]
    return any(line.get("frozen", {}).get("sha256") == want for line in ledger)


def freeze(command: str, fam: Family | None = None) -> Path:
    """Record a family's test split (styles and hash) in the project's ledger before its first evaluation."""
    fam = fam or FAMILIES["signal"]
    what = "the hidden-order testbed's" if fam.name == "signal" else f"the testbed's {fam.name} family's"
    line = test_ledger.entry(command, [], [f"{fam.partner_tag}:test"], fam.layouts, {}, None, "test",
                             frozen=split_fingerprint("test", fam),
                             note=f"{what} test split, frozen before its first evaluation")
    return test_ledger.append(line, project=True)


def cluster_classes(layout: str, library: artifacts.Library = None) -> np.ndarray:
    """For MESH from data: each found strategy's class, by the majority of its training partners."""
    record, _ = load_models(layout, library)
    fam = family_of(layout)
    labels = {s.name: s.label for s in fam.styles_of("train")}
    out = np.zeros(int(record["k"]), np.int64)
    for j in range(out.size):
        members = [labels[p] for p, c in record["partner_cluster"].items() if c == j]
        out[j] = np.bincount(members, minlength=len(fam.classes)).argmax() if members else j % len(fam.classes)
    return out


def maker(name: str, library: artifacts.Library = None):
    """``make(layout, seed)`` for a cook of the evaluation (``seed`` is also its PPO training seed)."""
    if name.startswith("oracle@"):
        t = int(name.split("@")[1])
        return lambda lay, seed: BeliefCook(experts(lay, seed, library), "oracle", reveal_at=t, name=name)
    if name.startswith(tuple(f"{f.cook_tag}:" for f in FAMILIES.values())):
        return lambda lay, seed: make_agent(name, lay, seed=seed)
    return lambda lay, seed: make_agent(name, lay, seed=seed, train_seed=seed, library=library)


def cell_dict(cell: Cell) -> dict:
    """A played cell as the JSON keeps it: per game its class, partner, soups, unpaid soups and the classes chosen."""
    return {"labels": cell.labels.tolist(), "partners": cell.partners, "soups": cell.soups.astype(int).tolist(),
            "wrong": cell.wrong.astype(int).tolist(),
            "chosen": {str(t): c.tolist() for t, c in cell.chosen.items()}, "seconds": round(cell.seconds, 2)}


def units(cell: dict, seeds: int) -> pd.Series:
    """Mean soups per (training seed, partner): the paired comparisons' units."""
    n = len(cell["soups"])
    per_seed = n // seeds
    seed = np.repeat(np.arange(seeds), per_seed)
    frame = pd.DataFrame({"seed": seed, "partner": cell["partners"], "soups": cell["soups"]})
    return frame.groupby(["seed", "partner"], sort=True)["soups"].mean()


def matched_wrong(cells: dict) -> tuple[dict, dict]:
    """Per game, the response of the partner's class (matched) and of the other class (wrong)."""
    r0, r1 = cells["hidden_br:0"], cells["hidden_br:1"]
    labels = np.asarray(r0["labels"])
    s = np.stack([r0["soups"], r1["soups"]])
    idx = np.arange(labels.size)
    base = {"labels": r0["labels"], "partners": r0["partners"]}
    return ({**base, "soups": s[labels, idx].tolist()}, {**base, "soups": s[1 - labels, idx].tolist()})


def compare(a: dict, b: dict, seeds: int) -> dict:
    """Paired mean difference a − b over (seed, partner) units and its two-sided paired t-test."""
    ua, ub = units(a, seeds), units(b, seeds)
    d = (ua - ub).to_numpy()
    p = float(stats.ttest_rel(ua.to_numpy(), ub.to_numpy()).pvalue) if np.any(d != d[0]) else (1.0 if d[0] == 0 else 0.0)
    return {"a_mean": float(ua.mean()), "b_mean": float(ub.mean()), "diff": float(d.mean()), "p": p, "units": int(d.size)}


def identification(cell: dict, switch: bool = False) -> dict:
    """Share of games whose belief names the partner's class (after a switch, the new one) and κ, per checkpoint."""
    labels = np.asarray(cell["labels"])
    out = {}
    for t, chosen in cell["chosen"].items():
        truth = labels ^ int(switch and int(t) > SWITCH_AT)
        c = np.asarray(chosen)
        guess = c < 0  # a cook still guessing: counted as a fair coin, half in each class
        conf = np.zeros((N_CLASSES, N_CLASSES))
        np.add.at(conf, (truth[~guess], c[~guess]), 1.0)
        for k in range(N_CLASSES):
            np.add.at(conf, (truth[guess], k), 1.0 / N_CLASSES)
        out[t] = {"accuracy": float(np.trace(conf) / conf.sum()), "kappa": cohen_kappa(conf)}
    return out


def best_single(cells: dict) -> str:
    """The single policy (either generalist) with more soups on average."""
    return max(SINGLES, key=lambda n: float(np.mean(cells[n]["soups"])))


COMPARISONS = (  # (a, b): b "best" is the better single policy of the kitchen
    ("matched", "wrong"), ("oracle@0", "best"), ("hidden-mesh", HISTORY), ("hidden-mesh", GENERALIST),
    ("hidden-adapt", HISTORY), ("hidden-adapt", GENERALIST), ("hidden-mesh", "hidden-mesh-permuted"),
    ("hidden-adapt", "hidden-permuted"), ("hidden-mesh", "hidden-adapt"),
    ("switch:hidden-mesh", f"switch:{HISTORY}"), ("switch:hidden-adapt", f"switch:{HISTORY}"),
)


def evaluate_layout(layout: str, split: str, games: int, seeds: tuple[int, ...], library: artifacts.Library = None,
                    progress=print) -> dict:
    """Every cell of one kitchen, its comparisons (Holm comes later, over every kitchen), identification and goals."""
    classes = cluster_classes(layout, library)
    fam = family_of(layout)
    cells: dict[str, dict] = {}
    plan = [(n, False) for n in (*RESPONSES, *SINGLES, *ADAPTIVE, *ORACLES, *fam.scripted)] + [(n, True) for n in SWITCHED]
    for name, switch in plan:
        class_of = (lambda c: classes[c]) if name.startswith("hidden-mesh") else None
        cell = play_cell(layout, maker(name, library), split, games, seeds, switch=switch, class_of=class_of)
        key = f"switch:{name}" if switch else name
        cells[key] = cell_dict(cell)
        progress(f"{layout}: {key:<26} soups {cell.soups.mean():5.2f}  unpaid {cell.wrong.mean():4.2f}  "
                 f"({cell.seconds:.0f}s)")
    cells["matched"], cells["wrong"] = matched_wrong(cells)
    best = best_single(cells)
    rows = []
    for a, b in COMPARISONS:
        bb = best if b == "best" else b
        rows.append({"layout": layout, "a": a, "b": bb, **compare(cells[a], cells[bb], len(seeds))})
    ident = {name: identification(cells[name]) for name in (*BELIEF_AGENTS, f"{fam.cook_tag}:adaptive")}
    ident.update({f"switch:{n}": identification(cells[f"switch:{n}"], switch=True) for n in ("hidden-adapt", "hidden-mesh")})
    costs = {n: step_cost(layout, maker(n, library)) for n in COST_AGENTS}
    recipe = recipe_of(layout, library)
    held = (BASE,) if recipe not in FROM_SCRATCH else ()
    steps = {n: _steps(layout, n, library) for n in (*held, BR.format(c=0), BR.format(c=1), GENERALIST, HISTORY)}
    record, _ = load_models(layout, library)
    return {"layout": layout, "split": split, "games": games, "seeds": list(seeds), "best_single": best, "recipe": recipe,
            "cells": cells, "comparisons": rows, "identification": ident, "step_ms": costs, "ppo_steps": steps,
            "recognition": {"ari": record["ari"], "n_hidden": record["n_hidden"], "k": record["k"],
                            "responses": record["responses"], "cluster_classes": classes.tolist()}}


def recipe_of(layout: str, library: artifacts.Library = None) -> str:
    """The responses' recipe (``mesh run hidden-train --recipe``), read from ``hidden_br_0``'s seed-0 manifest."""
    path = artifacts.artifact_path("train", layout, artifacts.seeded_name(BR.format(c=0), 0), ".json", library=library)
    m = artifacts.read_manifest(path)
    if m.get("recipe") == "bc":  # the paper's: against a found strategy's BC model, with its IRL reward
        return "bc"
    if "start" not in m:
        return "scratch"
    if "memory" in m:
        return "memory"
    return "shaped" if float(m["config"]["reward"].get("shaping_horizon", 0.0)) > 0 else "finetune"


def candidates(ledger: list[dict], fam: Family | None = None) -> list[dict]:
    """Every evaluation of a family's test split (default ``signal``) by ``mesh run hidden-eval`` in ``ledger``:
    date, commit, kitchens, recipe."""
    fam = fam or FAMILIES["signal"]
    return [{"date": line["date"], "commit": line["commit"][:7], "layouts": line["layouts"],
             "recipe": line.get("recipe", "?"), "train_seeds": line.get("seeds", {}).get("train_seeds", [])}
            for line in ledger
            if line.get("command", "").startswith("mesh run hidden-eval") and "frozen" not in line
            and line.get("split") == "test" and set(line.get("layouts", [])) <= set(fam.layouts)]


def _steps(layout: str, name: str, library: artifacts.Library) -> int:
    """PPO steps of a trained cook, from its seed-0 manifest."""
    path = artifacts.artifact_path("train", layout, artifacts.seeded_name(name, 0), ".json", library=library)
    return int(artifacts.read_manifest(path)["config"]["total_steps"])


def holm_all(results: list[dict]) -> None:
    """Holm over every comparison of every kitchen, in place."""
    rows = [r for res in results for r in res["comparisons"]]
    table = with_holm(pd.DataFrame(rows))
    for row, (_, t) in zip(rows, table.iterrows(), strict=True):
        row.update(p_holm=float(t["p_holm"]), verdict=t["verdict"], verdict_holm=t["verdict_holm"])
    for res in results:
        res["goals"] = goals(res)


def _row(res: dict, a: str, b: str) -> dict:
    return next(r for r in res["comparisons"] if r["a"] == a and r["b"] == b)


def goals(res: dict) -> dict:
    """The issue's goals for one kitchen, each with its number and whether it holds."""
    m, w, g = mean_soups(res, "matched"), mean_soups(res, "wrong"), mean_soups(res, GENERALIST)
    best = mean_soups(res, res["best_single"])
    o0 = mean_soups(res, "oracle@0")
    oracle_gain = o0 - best
    oracle_row = _row(res, "oracle@0", res["best_single"])
    mesh_gain = mean_soups(res, "hidden-mesh") - best
    gap = m - w
    q = res["identification"]["hidden-mesh"].get(str(QUARTER), {"accuracy": float("nan"), "kappa": float("nan")})
    curve = [mean_soups(res, f"oracle@{t}") for t in REVEALS]
    perm_gain = mean_soups(res, "hidden-mesh-permuted") - best
    out = {
        "wrong_cost": {"value": gap, "holds": gap >= 3.0},
        # a share of the matched − wrong gap means something only where matching pays at all
        "generalist_recovers": {"value": (g - w) / gap if gap > 0.5 else float("nan"),
                                "holds": bool(gap > 0.5 and (g - w) / gap <= 0.6)},
        "oracle_over_best": {"value": oracle_gain, "need": max(1.5, 0.2 * best),
                             "holds": oracle_gain >= max(1.5, 0.2 * best) and oracle_row["verdict_holm"] == "wins"},
        "mesh_ari": {"value": res["recognition"]["ari"], "holds": res["recognition"]["ari"] >= 0.9},
        "mesh_identified_quarter": {"value": q["accuracy"], "kappa": q["kappa"],
                                    "holds": q["accuracy"] >= 0.9 and q["kappa"] >= 0.8},
        "mesh_share_of_oracle": {"value": mesh_gain / oracle_gain if oracle_gain > 0 else float("nan"),
                                 "holds": bool(oracle_gain > 0 and mesh_gain / oracle_gain >= 0.7)},
        "mesh_over_history": {"value": _row(res, "hidden-mesh", HISTORY)["diff"],
                              "holds": _row(res, "hidden-mesh", HISTORY)["verdict_holm"] == "wins"},
        "permuted_loses_gain": {"value": perm_gain / mesh_gain if mesh_gain > 0 else float("nan"),
                                "holds": bool(mesh_gain > 0 and perm_gain / mesh_gain <= 0.5)},
        "reveal_curve_falls": {"value": curve, "holds": curve[0] > curve[-1]
                               and float(stats.spearmanr(REVEALS, curve).statistic) < 0},
        "step_ms": {"value": max(res["step_ms"].values()), "holds": max(res["step_ms"].values()) <= 2.0},
    }
    return {k: {kk: (bool(vv) if kk == "holds" else vv) for kk, vv in v.items()} for k, v in out.items()}


@dataclass
class Config:
    """``mesh run hidden-eval``'s options."""

    layout: list[str] = field(default_factory=list, metadata={"help": "kitchens (default: every kitchen of the family)"})
    family: str = field(default="signal", metadata={
        "help": f"the testbed family: {' or '.join(FAMILIES)} (hidden orders with a signal, or a handover counter the state forgets)"})
    split: str = field(default="test", metadata={"help": "partners' split: validation for checks, test to report"})
    games: int = field(default=10, metadata={"help": "games per partner and training seed"})
    train_seed: list[int] = field(default_factory=list, metadata={"help": "PPO training seeds (default 0 1 2)"})
    library: Path | None = field(default=None, metadata={"help": "library root of the trained cooks (default: cache, then shipped)"})
    freeze: bool = field(default=False, metadata={"help": "record the family's test split in the project's ledger and stop"})
    json: Path | None = field(default=None, metadata={"help": "write the numbers as JSON here", "output": "file"})
    md: Path | None = field(default=None, metadata={"help": "write the report here (default: print it)", "output": "file"})
    figure: Path | None = field(default=None, metadata={"help": "write the reveal-time figure (PNG) here", "output": "file"})
    from_json: list[Path] = field(default_factory=list, metadata={
        "help": "rebuild the report and figure from saved JSON, playing nothing (repeat to join kitchens run apart; Holm is redone over all)"})

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ConfigError(f"unknown testbed family '{self.family}'; known: {', '.join(FAMILIES)}.")
        fam = family(self.family)
        bad = [x for x in self.layout if x not in LAYOUTS]
        if bad:
            raise ConfigError(f"unknown testbed kitchen '{bad[0]}'; known: {', '.join(LAYOUTS)}.")
        other = [x for x in self.layout if x not in fam.layouts]
        if other:
            raise ConfigError(f"kitchen '{other[0]}' is of the {family_of(other[0]).name} family; "
                              f"pass --family {family_of(other[0]).name}.")
        if self.split not in SPLITS or self.split == "train":
            raise ConfigError(f"unknown evaluation split '{self.split}'; use validation or test.")
        if self.games < 1 or any(s < 0 for s in self.train_seed):
            raise ConfigError("--games must be at least 1 and --train-seed at least 0.")
        missing = [p for p in self.from_json if not Path(p).is_file()]
        if missing:
            raise ConfigError(f"--from-json: no such file {missing[0]}.")


def main(config: Config) -> int:
    """Freeze (``--freeze``), or evaluate every kitchen, Holm over all, record the test split's use, write JSON, report, figure."""
    cmd = portable_command(command_line("hidden-eval", config))
    fam = family(config.family)
    if config.freeze:
        path = freeze(cmd, fam)
        print(f"froze the {fam.name} family's test split ({split_fingerprint('test', fam)['sha256'][:12]}) in {portable_path(path)}")
        return 0
    if config.from_json:
        parts = [json.loads(Path(p).read_text()) for p in config.from_json]
        names = {part.get("family", "signal") for part in parts}
        if len(names) > 1:
            raise MeshError(f"--from-json: the files hold different families ({', '.join(sorted(names))}); join one family at a time.")
        fam = family(names.pop())
        out = {**parts[0], "results": [r for part in parts for r in part["results"]]}
        for res in out["results"]:  # JSON written before results named their recipe: read it from the library
            if "recipe" not in res:
                res["recipe"] = recipe_of(res["layout"], config.library)
                held = (BASE,) if res["recipe"] not in FROM_SCRATCH else ()
                res["ppo_steps"] = {n: _steps(res["layout"], n, config.library)
                                    for n in (*held, BR.format(c=0), BR.format(c=1), GENERALIST, HISTORY)}
        if len(parts) == 1:  # one file: its report re-rendered, its provenance kept
            out["sources"] = parts[0].get("sources", [])
        else:
            out["command"] = cmd
            out["sources"] = [portable_command(part["command"]) for part in parts]
        holm_all(out["results"])
        if config.json:  # the joined file without the per-game choices (identification is already computed)
            for res in out["results"]:
                for cell in res["cells"].values():
                    cell.pop("chosen", None)
            atomic_write_text(config.json, json.dumps(out, indent=None, separators=(",", ":"), default=float) + "\n")
    else:
        if config.split == "test" and not frozen(test_ledger.read(test_ledger.ledger_path(project=True)), "test", fam):
            flag = "" if fam.name == "signal" else f" --family {fam.name}"
            raise MeshError(f"the {fam.name} family's test split is not frozen; run `mesh run hidden-eval --freeze{flag}` first.")
        seeds = tuple(config.train_seed or [0, 1, 2])
        results = [evaluate_layout(lay, config.split, config.games, seeds, config.library)
                   for lay in (config.layout or fam.layouts)]
        holm_all(results)
        out = {"command": cmd, "split": config.split, "fingerprint": split_fingerprint(config.split, fam), "results": results}
        if fam.name != "signal":  # JSON of the signal family, written before families, has no key
            out["family"] = fam.name
        if config.json:
            atomic_write_text(config.json, json.dumps(out, indent=None, default=float) + "\n")
        if config.split == "test":
            agents = [*RESPONSES, *SINGLES, *ADAPTIVE, *ORACLES, *fam.scripted]
            test_ledger.record(cmd, agents, [f"{fam.partner_tag}:test", f"{fam.partner_tag}-switch:test"],
                               [r["layout"] for r in results],
                               {"seeds": list(seeds), "train_seeds": list(seeds)},
                               [r for r in (config.json, config.md, config.figure) if r is not None],
                               games=config.games, recipe=results[0]["recipe"], project=True)
    out["candidates"] = candidates(test_ledger.read(test_ledger.ledger_path(project=True)), fam)
    check = RECIPE_CHECKS[fam.name] if repo_root() is None else repo_root() / RECIPE_CHECKS[fam.name]
    if Path(check).is_file():
        out["recipe_check"] = json.loads(Path(check).read_text())
    if config.figure:
        report.figure(out, config.figure)
        if config.md:  # the report links the figure where it lies beside it
            out["figure_link"] = os.path.relpath(Path(config.figure).resolve(), Path(config.md).resolve().parent)
    text = "\n".join(report.lines(out)) + "\n"
    if config.md:
        atomic_write_text(config.md, text)
    else:
        print(text)
    return 0


__all__ = ["SCRIPTED", "cell_dict", "maker", "matched_wrong", "Config", "main", "evaluate_layout", "goals", "holm_all", "compare", "identification", "freeze",
           "frozen", "split_fingerprint", "COMPARISONS"]
