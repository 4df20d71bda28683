"""Effect sizes: classical, partial and generalized η² of the two-way within design, and Cohen's
d_av with a confidence interval for the paired post-hoc tests."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import optimize, stats


def sums_of_squares(cells: np.ndarray) -> dict[str, float]:
    """The sums of squares of a complete (n, a, b) array: effects ``A``, ``B``, ``AB``, subjects
    ``S``, errors ``AS``, ``BS``, ``ABS`` and the ``total`` (their sum)."""
    n, a, b = cells.shape
    mu = cells.mean()
    m_s, m_a, m_b = cells.mean(axis=(1, 2)), cells.mean(axis=(0, 2)), cells.mean(axis=(0, 1))
    m_ab, m_as, m_bs = cells.mean(axis=0), cells.mean(axis=2), cells.mean(axis=1)
    resid = (
        cells
        - m_ab[None]
        - m_as[:, :, None]
        - m_bs[:, None, :]
        + m_a[None, :, None]
        + m_b[None, None, :]
        + m_s[:, None, None]
        - mu
    )
    ss = {
        "A": n * b * np.sum((m_a - mu) ** 2),
        "B": n * a * np.sum((m_b - mu) ** 2),
        "AB": n * np.sum((m_ab - m_a[:, None] - m_b[None, :] + mu) ** 2),
        "S": a * b * np.sum((m_s - mu) ** 2),
        "AS": b * np.sum((m_as - m_s[:, None] - m_a[None, :] + mu) ** 2),
        "BS": a * np.sum((m_bs - m_s[:, None] - m_b[None, :] + mu) ** 2),
        "ABS": np.sum(resid**2),
    }
    out = {k: float(v) for k, v in ss.items()}
    out["total"] = float(np.sum((cells - mu) ** 2))
    return out


def eta_squared(cells: np.ndarray) -> pd.DataFrame:
    """η² of the effects A, B, A×B (rows in that order) of a complete (n, a, b) array.

    - ``n2`` classical: SS_effect / SS_total.
    - ``np2`` partial: SS_effect / (SS_effect + SS_error of that effect).
    - ``ng2`` generalized (Olejnik & Algina 2003; Bakeman 2005), every factor manipulated within
      subjects: SS_effect / (SS_effect + SS_subjects + SS_AS + SS_BS + SS_ABS).

    NaN where the denominator is zero (a measure without variance).
    """
    ss = sums_of_squares(cells)
    effects, errors = ("A", "B", "AB"), ("AS", "BS", "ABS")
    all_err = ss["S"] + ss["AS"] + ss["BS"] + ss["ABS"]
    rows = []
    for eff, err in zip(effects, errors, strict=True):
        e = ss[eff]
        rows.append(
            {
                "n2": _ratio(e, ss["total"]),
                "np2": _ratio(e, e + ss[err]),
                "ng2": _ratio(e, e + all_err),
            }
        )
    return pd.DataFrame(rows)


def _ratio(num: float, den: float) -> float:
    return num / den if den > 0 else float("nan")


def d_av(x: np.ndarray, y: np.ndarray) -> float:
    """Signed Cohen's d_av = mean(x - y) / sqrt((sd_x² + sd_y²) / 2) (NaN without variance)."""
    sd_av = math.sqrt((np.var(x, ddof=1) + np.var(y, ddof=1)) / 2)
    return float(np.mean(x - y) / sd_av) if sd_av > 0 else float("nan")


def d_av_ci(x: np.ndarray, y: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Confidence interval of :func:`d_av` for paired samples (Algina & Keselman, 2003).

    The paired t = mean(d) / (sd_d / √n) follows a noncentral t with n - 1 df; the interval of its
    noncentrality λ (where the observed t sits at the upper and lower (1 - level)/2 tails) is scaled
    to the d_av metric by sd_d / (√n · sd_av). Written here because scipy and pingouin offer no
    interval for d_av (pingouin's paired interval ignores the correlation of the two samples).
    NaN bounds when the differences are constant.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    diff = x - y
    sd_d = float(np.std(diff, ddof=1)) if n > 1 else 0.0
    sd_av = math.sqrt((np.var(x, ddof=1) + np.var(y, ddof=1)) / 2) if n > 1 else 0.0
    if n < 2 or sd_d == 0 or sd_av == 0:
        return float("nan"), float("nan")
    df = n - 1
    t = float(np.mean(diff) / (sd_d / math.sqrt(n)))
    tail = (1 - level) / 2
    scale = sd_d / (math.sqrt(n) * sd_av)
    lo = _noncentrality(t, df, 1 - tail)
    hi = _noncentrality(t, df, tail)
    return lo * scale, hi * scale


def _noncentrality(t: float, df: int, prob: float) -> float:
    """The λ with P(T <= t | noncentral t(df, λ)) = prob (the CDF falls as λ grows)."""

    def f(lam: float) -> float:
        return float(stats.nct.cdf(t, df, lam)) - prob

    width = 4.0 + 2.0 * math.sqrt(1.0 + t * t / (2.0 * df))
    lo, hi = t - width, t + width
    for _ in range(60):  # widen until the root is bracketed
        if f(lo) > 0 > f(hi):
            return float(optimize.brentq(f, lo, hi, xtol=1e-10))
        lo, hi = lo - width, hi + width
    return float("nan")
