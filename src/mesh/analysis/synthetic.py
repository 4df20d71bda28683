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
_BASES = {
    "soups": _BASE_SOUPS,
    "human_idle_s": _BASE_HUMAN_IDLE,
    "robot_idle_s": _BASE_ROBOT_IDLE,
    "concurrent_s": _BASE_CONCURRENT,
    "functional_delay_s": _BASE_DELAY,
}
_SDS = {
    "soups": 1.2,
    "human_idle_s": 4.0,
    "robot_idle_s": 4.0,
    "concurrent_s": 4.0,
    "functional_delay_s": 1.5,
}


def _effect(effects: dict, measure: str, layout: str, default: float = 0.0) -> float:
    value = effects.get(measure, default)
    return float(value.get(layout, default)) if isinstance(value, dict) else float(value)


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
    n_lay, n_ag = len(layouts), len(agents)
    n_cells = n_lay * n_ag
    sign = np.array([0.5 if j == 0 else -0.5 if j == 1 else 0.0 for j in range(n_ag)])
    scale = np.array([(noise_by_layout or {}).get(lay, 1.0) for lay in layouts])
    special = rng.permutation(n_participants)
    start = n_low_key_presses + n_key_press_outliers
    low_kp = np.isin(np.arange(n_total), special[:n_low_key_presses])
    outlier = np.isin(np.arange(n_total), special[n_low_key_presses:start])
    missing_cell = np.isin(np.arange(n_total), special[start : start + n_missing_cell])

    # Counterbalanced orders: a random layout order, and a random agent order within each layout.
    lay_order = np.array([rng.permutation(n_lay) for _ in range(n_total)])  # (n_total, n_lay)
    ag_order = np.array([[rng.permutation(n_ag) for _ in range(n_lay)] for _ in range(n_total)])
    pi = np.repeat(np.arange(n_total), n_cells)
    li = np.repeat(lay_order, n_ag, axis=1).ravel()
    ai = ag_order.reshape(n_total, n_cells).ravel()
    k = np.tile(np.arange(n_cells), n_total)
    completed = np.arange(n_total) < n_participants
    n_played = np.where(completed, n_cells, rng.integers(1, n_cells, n_total))
    low_round = np.where(low_kp, rng.integers(0, n_cells, n_total), -1)
    drop_round = np.where(missing_cell, rng.integers(0, n_cells, n_total), -1)

    cols: dict[str, np.ndarray] = {}
    for m, base in _BASES.items():
        effect = np.array([_effect(effects, m, lay) for lay in layouts])
        ability = rng.normal(0, _SDS[m], n_total)
        noise = rng.normal(0, 1, len(k)) * _SDS[m] * scale[li]
        cols[m] = np.asarray(base)[li % len(base)] + ability[pi] + sign[ai] * effect[li] + noise
    cols["soups"] = np.maximum(0, np.round(cols["soups"])).astype(int)
    for m in ("human_idle_s", "robot_idle_s", "concurrent_s", "functional_delay_s"):
        cols[m] = np.clip(cols[m], 0.0, 60.0)
    subj = np.array([_effect(effects, SUBJECTIVE, lay) for lay in layouts])
    latent = (
        rng.normal(0, 0.7, n_total)[pi] + sign[ai] * subj[li] / 4 + rng.normal(0, 0.6, len(k)) * scale[li]
    )
    items = np.clip(np.round(3 + latent[:, None] + rng.normal(0, 0.4, (len(k), 4))), 1, 5)
    items[rng.random(len(k)) < missing_q_rate] = np.nan
    rate = np.exp(rng.normal(np.log(150), 0.3, n_total)) * np.where(outlier, 25, 1)
    key_presses = np.where(k == low_round[pi], rng.integers(0, 10, len(k)), rng.poisson(rate[pi]))

    keep = (k < n_played[pi]) & (k != drop_round[pi])
    names = np.array([f"P{i:04d}" for i in range(n_total)])
    rounds = pd.DataFrame(
        {
            "participant": names[pi],
            "layout": np.asarray(layouts)[li],
            "agent": np.asarray(agents)[ai],
            "round_index": k,
            "soups": cols["soups"],
            "key_presses": key_presses,
            **{m: cols[m] for m in ("human_idle_s", "robot_idle_s", "concurrent_s", "functional_delay_s")},
            **{f"q{j + 1}": items[:, j] for j in range(4)},
        }
    )[keep].reset_index(drop=True)

    # A preference is asked after both rounds of a layout; dropouts never answer their last one.
    p_first = np.array([_effect(effects, "preference", lay, default=0.5) for lay in layouts])
    done = (np.arange(1, n_lay + 1)[None, :] * n_ag) <= n_played[:, None]
    done &= completed[:, None] | ((np.arange(1, n_lay + 1)[None, :] * n_ag) < n_played[:, None])
    first = rng.random((n_total, n_lay)) < p_first[lay_order]
    other = rng.integers(1, max(n_ag, 2), (n_total, n_lay)) if n_ag > 1 else np.zeros((n_total, n_lay), int)
    choice_idx = np.where(first, 0, other)
    pp, jj = np.nonzero(done)
    prefs = pd.DataFrame(
        {
            "participant": names[pp],
            "layout": np.asarray(layouts)[lay_order[pp, jj]],
            "choice": np.asarray(agents)[choice_idx[pp, jj]],
        }
    )
    orders = [
        "|".join(
            f"{layouts[lay_order[i, j]]}:{','.join(agents[a] for a in ag_order[i, j])}" for j in range(n_lay)
        )
        for i in range(n_total)
    ]
    participants = pd.DataFrame(
        {"participant": names, "completed": completed, "condition_order": orders, "simulated": True}
    )
    return {"participants": participants, "rounds": rounds, "preferences": prefs}


#: Effects shaped like the paper's findings (§VII), for demos: MESH serves more orders in Cramped Room
#: and Forced Coordination, idles less, is more concurrent, is rated more fluent in three layouts, and
#: is preferred in Forced Coordination (the baseline in Coordination Ring).
PAPER_LIKE_EFFECTS: dict = {
    "soups": {"cramped_room": 1.0, "forced_coordination": 1.5},
    "robot_idle_s": -4.0,
    "human_idle_s": -2.0,
    "concurrent_s": {
        "cramped_room": 2.5,
        "asymmetric_advantages": 4.0,
        "counter_circuit": 3.0,
        "forced_coordination": 5.0,
    },
    "subjective_fluency": {"cramped_room": 2.0, "asymmetric_advantages": 2.0, "forced_coordination": 3.0},
    "preference": {"forced_coordination": 0.8, "coordination_ring": 0.3},
}


def demo_study(n_participants: int, seed: int = 0) -> dict[str, pd.DataFrame]:
    """A paper-like synthetic study with a few participants for every exclusion rule and one missing cell."""
    n_extra = max(1, n_participants // 15)
    return make_study(
        n_participants,
        PAPER_LIKE_EFFECTS,
        seed,
        n_incomplete=n_extra,
        n_low_key_presses=n_extra,
        n_key_press_outliers=1,
        n_missing_cell=1,
        missing_q_rate=0.01,
    )
