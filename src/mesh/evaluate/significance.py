"""Corrections and agreement for the comparison tables: Holm over cells, Cohen's κ, seed spread.

* :func:`holm` adjusts the p-values of a family of cells (statsmodels' Holm step-down);
  :func:`with_holm` adds ``p_holm`` and the corrected verdict beside the uncorrected one to a
  paired table (:func:`mesh.evaluate.experiments.paired_population_table`);
* :func:`cohen_kappa` is agreement beyond chance of a confusion table (rows: truth, columns:
  guess), so identification accuracy is read against what always naming the common label scores;
* :func:`seed_spread` gives, per cell, the paired mean difference of every PPO training seed.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from statsmodels.stats.multitest import multipletests


def holm(pvalues, alpha: float = 0.05) -> np.ndarray:
    """Holm-adjusted p-values (same order; empty in, empty out)."""
    p = np.asarray(pvalues, np.float64)
    if p.size == 0:
        return p
    return multipletests(np.nan_to_num(p, nan=1.0), alpha=alpha, method="holm")[1]


def verdict(diff: float, p: float, alpha: float = 0.05) -> str:
    """``wins`` / ``loses`` where the two-sided test rejects at ``alpha``, else ``ties``."""
    if p < alpha:
        return "wins" if diff > 0 else "loses"
    return "ties"


def with_holm(table: pd.DataFrame, alpha: float = 0.05) -> pd.DataFrame:
    """``table`` (one row per cell, columns ``diff`` and ``p``) with ``verdict`` (uncorrected),
    ``p_holm`` (Holm over the table's cells) and ``verdict_holm``."""
    out = table.copy()
    if out.empty:
        return out.assign(verdict=[], p_holm=[], verdict_holm=[])
    out["verdict"] = [verdict(d, p, alpha) for d, p in zip(out["diff"], out["p"], strict=True)]
    out["p_holm"] = holm(out["p"].to_numpy(), alpha)
    out["verdict_holm"] = [verdict(d, p, alpha) for d, p in zip(out["diff"], out["p_holm"], strict=True)]
    return out


def cohen_kappa(confusion) -> float:
    """Cohen's κ of a square confusion table: (p_o − p_e) / (1 − p_e); 0 where p_e = 1 (one label
    in truth and guesses alike) and NaN for an empty table."""
    m = np.asarray(confusion, np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise ValueError(f"a confusion table must be square, got shape {m.shape}")
    n = m.sum()
    if n == 0:
        return float("nan")
    po = np.trace(m) / n
    pe = float((m.sum(axis=1) * m.sum(axis=0)).sum() / n**2)
    return 0.0 if pe >= 1.0 else float((po - pe) / (1.0 - pe))


def seed_spread(df: pd.DataFrame, a: str, b: str, measure: str = "soups") -> pd.DataFrame:
    """Per (layout, agent_index): the mean paired difference a − b of every training seed
    (``seed_diffs``), their minimum, maximum and SD."""
    rows = []
    for (layout, idx), g in df.groupby(["layout", "agent_index"], sort=False):
        diffs = []
        for _, s in g.groupby("train_seed", sort=True):
            per = s.groupby(["member", "agent"])[measure].mean().unstack("agent")
            if a in per and b in per:
                diffs.append(float((per[a] - per[b]).mean()))
        if diffs:
            rows.append({"layout": layout, "agent_index": int(idx), "seed_diffs": [round(d, 3) for d in diffs],
                         "seed_min": min(diffs), "seed_max": max(diffs),
                         "seed_sd": float(np.std(diffs, ddof=1)) if len(diffs) > 1 else 0.0})
    return pd.DataFrame(rows)


__all__ = ["holm", "verdict", "with_holm", "cohen_kappa", "seed_spread"]
