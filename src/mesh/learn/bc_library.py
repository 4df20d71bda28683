"""Training a layout's BC models into the policy library, with their manifests and BC+BC soups.

``bc_all``, ``h_proxy`` and ``bc_<k>`` (see :mod:`mesh.learn.bc` for the model and its fitting).
This module plays the trained models with each other through :mod:`mesh.evaluate.harness`; it is
kept apart from :mod:`mesh.learn.bc`, which the agent library imports, so that loading an agent
never reaches the evaluation harness (that imports the library back).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from mesh.agents.bc_agent import BCAgent
from mesh.data import load_trials
from mesh.errors import ArtifactError
from mesh.learn.bc import BCConfig, FitInfo, bc_dataset, fit_bc, heldout_report
from mesh.policies import artifacts
from mesh.policies.bc import BCPolicy
from mesh.rollouts.play import play
from mesh.strategy import load_assignments


def _strategy_assignments(layout: str, protocol: str, log) -> dict[str, int] | None:
    """The layout's committed strategy assignments, or None (said through ``log``) when none are fitted."""
    try:
        return load_assignments(layout, protocol)
    except ArtifactError as exc:
        log(f"{layout}/{protocol}: skipping the per-strategy models bc_<k>: {exc}")
        return None


def bcbc_soups(policy: BCPolicy, partner: BCPolicy | None, layout: str, games: int, seed: int) -> dict:
    """Soups per 400 steps of ``policy`` with ``partner`` (itself by default), both player orders."""
    partner = partner or policy
    out = {}
    for idx in (0, 1):
        res = play(BCAgent(policy, seed=seed), BCAgent(partner, seed=seed + 1), layout, games, seed, idx)
        out[f"agent_index_{idx}"] = {"soups_mean": float(res.soups.mean()), "soups_sd": float(res.soups.std(ddof=1))}
    out["soups_mean"] = float(np.mean([v["soups_mean"] for v in out.values()]))
    return out


def train_bc_models(layout: str, protocol: str = "train", config: BCConfig | None = None,
                    assignments: dict[str, int] | None = None, out_root: Path | None = None,
                    command: str | None = None, names: tuple[str, ...] | None = None,
                    log=print) -> dict[str, dict]:
    """Train, save and describe a layout's BC models; returns {name: metrics}.

    Saves ``bc_all``, ``h_proxy`` and (when strategy assignments exist, from ``assignments`` or
    :func:`mesh.strategy.load_assignments`) ``bc_<k>`` into the protocol's artefact folder, each
    with a manifest. ``names`` restricts which are trained (e.g. ``("bc_all",)``).
    """
    cfg = config or BCConfig()
    artifacts.check_protocol(protocol)
    trials = load_trials(layouts=[layout])
    train = [t for t in trials if t.split == "train"]
    test = [t for t in trials if t.split == "test"]
    pool = train if protocol == "train" else trials
    folder = artifacts.artifact_dir(protocol, layout, out_root)
    cmd = command or f"mesh train --layout {layout} --protocol {protocol} --stage bc"
    results: dict[str, dict] = {}

    def finish(name: str, policy: BCPolicy, info: FitInfo, teams, heldout: dict | None) -> None:
        metrics = {"fit": {k: v for k, v in asdict(info).items() if k != "history"},
                   "train_teams": [t.trial_id for t in teams]}
        if heldout is not None:
            metrics["heldout"] = heldout
        if cfg.eval_games > 0:
            metrics["bc_bc_soups"] = bcbc_soups(policy, None, layout, cfg.eval_games, cfg.seed)
        policy.save(folder / f"{name}.pt")
        artifacts.write_manifest(folder / f"{name}.json", cmd, cfg.seed, metrics, asdict(cfg),
                                 kind="bc", layout=layout, protocol=protocol, name=name)
        results[name] = metrics
        soups = metrics.get("bc_bc_soups", {}).get("soups_mean", float("nan"))
        part = "non_stay_steps" if cfg.stay_policy == "drop" else "all_steps"
        acc = (heldout or {}).get(part, {}).get("accuracy", float("nan"))
        log(f"{layout}/{protocol}/{name}: {info.epochs} epochs, {info.seconds:.1f}s, val loss {info.val_loss:.3f}, "
            f"held-out acc ({part}) {acc:.3f}, BC+BC soups {soups:.2f}")

    def _split(ts):
        return bc_dataset(ts, cfg.stay_policy, cfg.val_frac, cfg.seed)

    want = set(names) if names else None
    base = None
    if want is None or "bc_all" in want or any(n.startswith("bc_") and n != "bc_all" for n in want):
        X, y, v = _split(pool)
        base, info = fit_bc(X, y, cfg, val_mask=v)
        if want is None or "bc_all" in want:
            finish("bc_all", base, info, pool, heldout_report(base, pool, test, cfg.stay_policy) if protocol == "train"
                   else None)
    if want is None or "h_proxy" in want:
        X, y, v = _split(test)
        hp, info = fit_bc(X, y, cfg, val_mask=v)
        finish("h_proxy", hp, info, test, heldout_report(hp, test, train, cfg.stay_policy))
    assign = assignments if assignments is not None else _strategy_assignments(layout, protocol, log)
    if assign and base is not None:
        by_id = {t.trial_id: t for t in pool}
        for k in sorted(set(assign.values())):
            name = f"bc_{k}"
            if want is not None and name not in want:
                continue
            teams = [by_id[tid] for tid, s in sorted(assign.items()) if s == k and tid in by_id]
            if not teams:
                continue
            X, y, v = _split(teams)
            pol, info = fit_bc(X, y, cfg, init=base, finetune=True, val_mask=v)
            finish(name, pol, info, teams, None)
    return results
