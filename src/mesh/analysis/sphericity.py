"""Greenhouse-Geisser epsilon and Mauchly's test for every effect of a two-way within design.

Computed here, not read from pingouin, because pingouin's two-way ``rm_anova`` reports epsilon and
sphericity for all three effects only from version 0.7 on. For an effect with ``d`` degrees of
freedom the covariance ``S`` of the (a*b) cells is projected on the effect's orthonormal contrasts
(Kronecker products of normalised Helmert contrasts and averaging vectors): ``M = C' S C``. Then
``eps = tr(M)^2 / (d tr(M^2))`` and Mauchly's ``W = det(M) / (tr(M)/d)^d``. Its p comes from the
chi-square approximation of R's ``mauchly.test`` (``approximation="second-order"``, the default:
second-order term included, ``k`` = number of cells, which is also what pingouin >= 0.7 reports) or
from the first-order chi-square alone (``"first-order"``, as SPSS reports it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

MAUCHLY_APPROXIMATIONS: tuple[str, ...] = ("second-order", "first-order")


def helmert(k: int) -> np.ndarray:
    """Orthonormal contrasts for a factor with ``k`` levels, shape (k, k-1)."""
    c = np.zeros((k, k - 1))
    for j in range(1, k):
        c[:j, j - 1] = 1.0
        c[j, j - 1] = -float(j)
        c[:, j - 1] /= np.linalg.norm(c[:, j - 1])
    return c


def effect_contrasts(a: int, b: int) -> dict[str, np.ndarray]:
    """Contrast matrices (a*b, d) for the effects 'A', 'B' and 'A*B' on cells ordered A-major."""
    mean_a = np.ones((a, 1)) / np.sqrt(a)
    mean_b = np.ones((b, 1)) / np.sqrt(b)
    return {
        "A": np.kron(helmert(a), mean_b),
        "B": np.kron(mean_a, helmert(b)),
        "A*B": np.kron(helmert(a), helmert(b)),
    }


@dataclass
class Sphericity:
    """Epsilon and Mauchly's test of one effect; ``W`` is NaN and ``p`` 1 when d <= 1, and ``p`` is
    NaN with ``spherical`` False (so the GG correction applies) when there are fewer than d + 1 subjects."""

    eps: float
    W: float
    chi2: float
    p: float
    spherical: bool


def gg_epsilon(M: np.ndarray) -> float:
    """Greenhouse-Geisser epsilon of a contrast covariance matrix (1 when d <= 1)."""
    d = M.shape[0]
    if d <= 1:
        return 1.0
    tr2 = float(np.trace(M @ M))
    if tr2 <= 0:
        return 1.0
    return float(min(np.trace(M) ** 2 / (d * tr2), 1.0))


def mauchly(
    M: np.ndarray, df_resid: int, k: int, alpha: float = 0.05, approximation: str = "second-order"
) -> Sphericity:
    """Mauchly's test on a (d, d) contrast covariance with ``df_resid`` = n - 1 and ``k`` cells;
    ``approximation`` is one of :data:`MAUCHLY_APPROXIMATIONS`."""
    if approximation not in MAUCHLY_APPROXIMATIONS:
        raise ValueError(f"approximation must be one of {MAUCHLY_APPROXIMATIONS}, not {approximation!r}")
    d = M.shape[0]
    eps = gg_epsilon(M)
    if d <= 1:
        return Sphericity(eps, float("nan"), float("nan"), 1.0, True)
    if df_resid < d:  # too few subjects: M is singular and the test undefined; correct anyway
        return Sphericity(eps, float("nan"), float("nan"), float("nan"), False)
    sign, logdet = np.linalg.slogdet(M)
    tr = float(np.trace(M))
    log_w = logdet - d * np.log(tr / d) if sign > 0 and tr > 0 else -np.inf
    dof = d * (d + 1) / 2 - 1
    f = 1 - (2 * d**2 + d + 2) / (6 * d * df_resid)
    chi2 = -df_resid * f * log_w
    w2 = (d + 2) * (d - 1) * (d - 2) * (2 * d**3 + 6 * d**2 + 3 * k + 2) / (288 * (df_resid * d * f) ** 2)
    p1, p2 = stats.chi2.sf(chi2, dof), stats.chi2.sf(chi2, dof + 4)
    p = float(np.clip(p1 + w2 * (p2 - p1), 0.0, 1.0)) if approximation == "second-order" else float(p1)
    return Sphericity(eps, float(np.exp(log_w)), float(chi2), p, bool(p > alpha))


def two_way_sphericity(
    cells: np.ndarray, alpha: float = 0.05, approximation: str = "second-order"
) -> dict[str, Sphericity]:
    """Epsilon and Mauchly's test for 'A', 'B', 'A*B' from a (n_subjects, a, b) array of cell values."""
    n, a, b = cells.shape
    S = np.cov(cells.reshape(n, a * b), rowvar=False, ddof=1)
    return {
        name: mauchly(C.T @ S @ C, n - 1, a * b, alpha, approximation)
        for name, C in effect_contrasts(a, b).items()
    }


def gg_corrected_p(F: float, ddof1: float, ddof2: float, eps: float) -> float:
    """p of the F test with Greenhouse-Geisser corrected degrees of freedom."""
    return float(stats.f.sf(F, ddof1 * eps, ddof2 * eps))
