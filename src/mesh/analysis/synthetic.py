"""A synthetic user study with known effects, in the tidy-table format (for tests and power studies).

Effects are given per measure as the difference ``mean(agents[0]) - mean(agents[1])`` before rounding
and clipping, either one number for every layout or a ``{layout: number}`` dict. The
``subjective_fluency`` effect is in points of the 4-item sum (each item moves by a quarter of it);
``preference`` is the probability that a participant prefers ``agents[0]`` (default 0.5).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from mesh.analysis.errors import AnalysisError
from mesh.analysis.measures import MEASURES, SUBJECTIVE

STUDY_LAYOUTS: tuple[str, ...] = (
    "cramped_room",
    "coordination_ring",
    "asymmetric_advantages",
    "counter_circuit",
    "forced_coordination",
)
STUDY_AGENTS: tuple[str, ...] = ("mesh", "baseline")

# Per-layout base means of the simulated measures (60 s rounds).
_BASE_SOUPS = (7.0, 5.0, 9.0, 4.0, 3.0)
_BASE_HUMAN_IDLE = (18.0, 22.0, 15.0, 20.0, 25.0)
_BASE_ROBOT_IDLE = (20.0, 24.0, 18.0, 22.0, 30.0)
_BASE_CONCURRENT = (25.0, 20.0, 30.0, 22.0, 15.0)
_BASE_DELAY = (6.0, 7.0, 5.0, 8.0, 9.0)


def _effect(effects: dict, measure: str, layout: str) -> float:
    value = effects.get(measure, 0.0)
    return float(value.get(layout, 0.0)) if isinstance(value, dict) else float(value)


def _check_effects(effects: dict) -> None:
    unknown = sorted(set(effects) - set(MEASURES) - {"preference"})
    if unknown:
        raise AnalysisError(f"Unknown effect key(s) {unknown}; use measure names or 'preference'.")


def make_study(
    n_participants: int,
    effects: dict | None = None,
    seed: int = 0,
    *,
    layouts: tuple[str, ...] = STUDY_LAYOUTS,
    agents: tuple[str, ...] = STUDY_AGENTS,
    n_incomplete: int = 0,
    n_low_key_presses: int = 0,
    n_key_press_outliers: int = 0,
    n_missing_cell: int = 0,
    missing_q_rate: float = 0.0,
    noise_by_layout: dict[str, float] | None = None,
) -> dict[str, pd.DataFrame]:
    """Simulate ``n_participants`` completers plus ``n_incomplete`` dropouts, one round per
    (layout, agent), counterbalanced orders; returns ``participants``, ``rounds``, ``preferences``.

    ``n_low_key_presses`` completers get one round with fewer than 10 key presses,
    ``n_key_press_outliers`` press keys 25 times as often, ``n_missing_cell`` lose one round row, and
    each round's Likert answers are missing with probability ``missing_q_rate``.
    ``noise_by_layout`` scales the round-level noise per layout (to break sphericity).
    """
    effects = dict(effects or {})
    _check_effects(effects)
    rng = np.random.default_rng(seed)
    n_total = n_participants + n_incomplete
    sign = {a: (0.5 if i == 0 else -0.5 if i == 1 else 0.0) for i, a in enumerate(agents)}
    bases = {
        "soups": _BASE_SOUPS,
        "human_idle_s": _BASE_HUMAN_IDLE,
        "robot_idle_s": _BASE_ROBOT_IDLE,
        "concurrent_s": _BASE_CONCURRENT,
        "functional_delay_s": _BASE_DELAY,
    }
    sds = {"soups": 1.2, "human_idle_s": 4.0, "robot_idle_s": 4.0, "concurrent_s": 4.0, "functional_delay_s": 1.5}
    n_cells = len(layouts) * len(agents)
    special = rng.permutation(n_participants)
    low_kp = set(special[:n_low_key_presses])
    outliers = set(special[n_low_key_presses : n_low_key_presses + n_key_press_outliers])
    start = n_low_key_presses + n_key_press_outliers
    missing_cell = set(special[start : start + n_missing_cell])

    participants, rounds, prefs = [], [], []
    for i in range(n_total):
        pid = f"P{i:04d}"
        completed = i < n_participants
        ability = {m: rng.normal(0, sds[m]) for m in bases}
        fluency = rng.normal(0, 0.7)
        rate = np.exp(rng.normal(np.log(150), 0.3)) * (25 if i in outliers else 1)
        order = [(layouts[j], list(rng.permutation(agents))) for j in rng.permutation(len(layouts))]
        n_played = n_cells if completed else int(rng.integers(1, n_cells))
        low_round = int(rng.integers(n_cells)) if i in low_kp else -1
        drop_round = int(rng.integers(n_cells)) if i in missing_cell else -1
        k = 0
        for layout, agent_order in order:
            li = layouts.index(layout)
            scale = (noise_by_layout or {}).get(layout, 1.0)
            for agent in agent_order:
                if k >= n_played:
                    break
                row = {"participant": pid, "layout": layout, "agent": agent, "round_index": k}
                for m, base in bases.items():
                    mu = base[li % len(base)] + ability[m] + sign[agent] * _effect(effects, m, layout)
                    row[m] = mu + rng.normal(0, sds[m] * scale)
                row["soups"] = int(max(0, round(row["soups"])))
                for m in ("human_idle_s", "robot_idle_s", "concurrent_s", "functional_delay_s"):
                    row[m] = float(np.clip(row[m], 0.0, 60.0))
                latent = fluency + sign[agent] * _effect(effects, SUBJECTIVE, layout) / 4 + rng.normal(0, 0.6 * scale)
                answered = rng.random() >= missing_q_rate
                for q in ("q1", "q2", "q3", "q4"):
                    val = int(np.clip(round(3 + latent + rng.normal(0, 0.4)), 1, 5))
                    row[q] = val if answered else np.nan
                row["key_presses"] = int(rng.integers(0, 10)) if k == low_round else int(rng.poisson(rate))
                if k != drop_round:
                    rounds.append(row)
                k += 1
            if k <= n_played and (completed or k < n_played):
                p_first = _effect({"preference": 0.5, **effects}, "preference", layout)
                others = list(agents[1:])
                choice = agents[0] if rng.random() < p_first else others[int(rng.integers(len(others)))]
                prefs.append({"participant": pid, "layout": layout, "choice": choice})
        orders = "|".join(f"{lay}:{','.join(ags)}" for lay, ags in order)
        participants.append({"participant": pid, "completed": completed, "condition_order": orders})

    round_cols = ["participant", "layout", "agent", "round_index", "soups", "key_presses",
                  "human_idle_s", "robot_idle_s", "concurrent_s", "functional_delay_s", "q1", "q2", "q3", "q4"]
    return {
        "participants": pd.DataFrame(participants),
        "rounds": pd.DataFrame(rounds, columns=round_cols),
        "preferences": pd.DataFrame(prefs, columns=["participant", "layout", "choice"]),
    }
