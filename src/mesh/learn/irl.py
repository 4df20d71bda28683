"""Maximum-entropy IRL of a linear reward θ·φ over the 6 event features, one θ_k per strategy.

Trajectories are cut into segments of ``segment_len`` steps; a segment's features f are its event
counts (:mod:`mesh.learn.irl_features`). The MaxEnt model is p(ξ) ∝ exp(θ·f(ξ)); its partition
function is estimated by importance weighting over a sample set S of segments,

    Z(θ) ≈ Σ_s w_s exp(θ·f_s),   w_s ∝ 1 / q(s),

so the negative log-likelihood of strategy k's demonstration segments D_k is

    L(θ) = -mean_{d∈D_k} θ·f_d + log Σ_s w_s exp(θ·f_s) + (λ/2)‖θ‖²,

convex in θ (a log-sum-exp of linear functions plus a quadratic), minimised with L-BFGS. The
sample set is all teams of the layout plus BC+BC rollouts; each source gets equal total weight
(q is the equal mixture of the sources' empirical distributions). Features are divided by their
sample-set standard deviation for fitting; θ is reported back in per-event units.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize
from scipy.special import logsumexp

from mesh.agents.library import load
from mesh.data import load_trials
from mesh.errors import ArtifactError
from mesh.learn.irl_features import (
    FEATURE_NAMES,
    onion_role_assignments,
    rollout_team_features,
    segment_features,
    trial_team_features,
)
from mesh.policies import artifacts
from mesh.rollouts.play import play
from mesh.strategy import load_assignments


@dataclass
class IRLConfig:
    """Every IRL hyperparameter (saved in irl_theta.json)."""

    segment_len: int = 100  # steps per segment (15 s of play)
    l2: float = 0.1  # λ, on standardised features
    rollout_games: int = 50  # BC+BC games (400 steps, each player order) added to the sample set
    rollout_horizon: int = 400
    max_iter: int = 500
    seed: int = 0


def maxent_objective(theta: np.ndarray, demo: np.ndarray, samples: np.ndarray, log_w: np.ndarray,
                     l2: float) -> tuple[float, np.ndarray]:
    """L(θ) and its gradient (see the module docstring)."""
    s = samples @ theta + log_w
    lz = logsumexp(s)
    p = np.exp(s - lz)
    val = -float(demo.mean(axis=0) @ theta) + float(lz) + 0.5 * l2 * float(theta @ theta)
    grad = -demo.mean(axis=0) + p @ samples + l2 * theta
    return val, grad


def maxent_irl(demo: np.ndarray, samples: np.ndarray, sample_log_weights: np.ndarray | None = None,
               l2: float = 0.1, max_iter: int = 500, standardise: bool = True) -> tuple[np.ndarray, dict]:
    """θ (per raw feature unit) maximising the MaxEnt likelihood of ``demo`` (D, F) rows.

    ``samples`` (S, F) are the partition function's segments with log importance weights
    ``sample_log_weights`` (S,) (uniform when None). Returns θ and fit info.
    """
    demo = np.asarray(demo, np.float64)
    samples = np.asarray(samples, np.float64)
    if demo.ndim != 2 or samples.ndim != 2 or demo.shape[1] != samples.shape[1] or len(demo) == 0:
        raise ValueError("demo and samples must be non-empty (D, F) and (S, F) arrays.")
    log_w = np.zeros(len(samples)) if sample_log_weights is None else np.asarray(sample_log_weights, np.float64)
    log_w = log_w - logsumexp(log_w)
    scale = samples.std(axis=0) if standardise else np.ones(samples.shape[1])
    scale[scale < 1e-9] = 1.0
    res = minimize(maxent_objective, np.zeros(samples.shape[1]), args=(demo / scale, samples / scale, log_w, l2),
                   jac=True, method="L-BFGS-B", options={"maxiter": max_iter})
    theta = res.x / scale
    info = {"converged": bool(res.success), "iterations": int(res.nit), "objective": float(res.fun),
            "theta_standardised": res.x.tolist(), "feature_scale": scale.tolist()}
    return theta, info


def source_log_weights(sources: list[np.ndarray]) -> np.ndarray:
    """Log weights giving each source (an (S_i, F) array) equal total weight."""
    return np.concatenate([np.full(len(s), -np.log(max(len(s), 1))) for s in sources])


def bc_rollout_segments(layout: str, protocol: str, cfg: IRLConfig, library: Path | None = None) -> np.ndarray:
    """Segments of bc_all+bc_all games from the library (the output library ``library`` first; both player orders)."""
    segs = []
    for idx in (0, 1):
        a = load("bc_all", layout, protocol=protocol, seed=cfg.seed, library=library)
        b = load("bc_all", layout, protocol=protocol, seed=cfg.seed + 1, library=library)
        roll = play(a, b, layout, cfg.rollout_games, seed=cfg.seed + 31 * idx, agent_index=idx,
                    horizon=cfg.rollout_horizon)
        for g in rollout_team_features(roll.codes, roll.flags):
            segs.append(segment_features(g, cfg.segment_len))
    return np.concatenate(segs)


def fit_strategy_rewards(layout: str, protocol: str = "train", assignments: dict[str, int] | None = None,
                         config: IRLConfig | None = None, out_root: Path | None = None,
                         command: str | None = None, use_standin: bool = False, log=print) -> dict:
    """θ_k for every strategy k of a layout; writes ``irl_theta.json`` and returns its content.

    Assignments come from ``assignments``, else :func:`mesh.strategy.load_assignments`, else (only
    with ``use_standin``) :func:`mesh.learn.irl_features.onion_role_assignments`.
    """
    cfg = config or IRLConfig()
    artifacts.check_protocol(protocol)
    assign, source = assignments, "given"
    if assign is None:
        source = "mesh.strategy"
        try:
            assign = load_assignments(layout, protocol)  # a missing result: the one-sentence ArtifactError
        except ArtifactError as exc:
            if not use_standin:
                raise
            log(f"{layout}/{protocol}: {exc} Using the onion-role stand-in assignment instead.")
            assign, source = onion_role_assignments(layout, protocol), "standin:onion_role"
    trials = load_trials(split=None if protocol == "all" else "train", layouts=[layout])
    team_segs = {t.trial_id: segment_features(trial_team_features(t), cfg.segment_len) for t in trials}
    human = np.concatenate(list(team_segs.values()))
    rollouts = bc_rollout_segments(layout, protocol, cfg, out_root) if cfg.rollout_games > 0 else np.zeros((0, 6))
    sources = [human] + ([rollouts] if len(rollouts) else [])
    samples = np.concatenate(sources)
    log_w = source_log_weights(sources)
    thetas, infos = {}, {}
    for k in sorted(set(assign.values())):
        teams = [tid for tid, s in sorted(assign.items()) if s == k and tid in team_segs]
        if not teams:
            continue
        demo = np.concatenate([team_segs[t] for t in teams])
        theta, info = maxent_irl(demo, samples, log_w, cfg.l2, cfg.max_iter)
        thetas[str(k)] = theta.tolist()
        info.update(teams=teams, n_demo_segments=int(len(demo)),
                    demo_mean_features=demo.mean(axis=0).tolist())
        infos[str(k)] = info
        unit = theta / (np.linalg.norm(theta) or 1.0)
        log(f"{layout}/{protocol} θ_{k} ({len(teams)} teams): " + ", ".join(
            f"{n}={v:+.2f}" for n, v in zip(FEATURE_NAMES, unit, strict=True)))
    units = {k: (np.asarray(v) / (np.linalg.norm(v) or 1.0)).tolist() for k, v in thetas.items()}
    keys = sorted(units, key=int)
    cosine = [[float(np.dot(units[a], units[b])) for b in keys] for a in keys]
    metrics = {"n_sample_segments": int(len(samples)), "n_human_segments": int(len(human)),
               "n_rollout_segments": int(len(rollouts)), "sample_mean_features": samples.mean(axis=0).tolist(),
               "per_strategy": infos, "assignment_source": source, "theta_cosine": cosine}
    folder = artifacts.artifact_dir(protocol, layout, out_root)
    cmd = command or f"mesh train --layout {layout} --protocol {protocol} --stage irl"
    doc = {"features": list(FEATURE_NAMES), "theta": thetas, "theta_unit": units}
    artifacts.write_manifest(folder / "irl_theta.json", cmd, cfg.seed, metrics, asdict(cfg), kind="irl",
                             layout=layout, protocol=protocol, name="irl_theta", **doc)
    return {**doc, "metrics": metrics}
