"""Two-way (layout x agent) repeated-measures ANOVA with sphericity correction, and per-layout
paired post-hoc tests with Bonferroni correction."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pandas as pd
import pingouin as pg
from scipy import stats

from mesh.analysis.measures import cell_cube
from mesh.analysis.sphericity import gg_corrected_p, two_way_sphericity

SUBJECT, LAYOUT, AGENT = "participant", "layout", "agent"
SOURCES = (LAYOUT, AGENT, f"{LAYOUT} * {AGENT}")


def _norm(col: str) -> str:
    """pingouin < 0.7 names columns 'p-unc', 'p-GG-corr'; >= 0.7 'p_unc', 'p_GG_corr'."""
    return col.replace("-", "_")


def cell_array(long: pd.DataFrame, dv: str) -> tuple[np.ndarray, list[str], list[str]]:
    """(n_subjects, n_layouts, n_agents) array of a complete long table, with the level orders
    (order of first appearance)."""
    layouts = list(dict.fromkeys(long[LAYOUT]))
    agents = list(dict.fromkeys(long[AGENT]))
    cube, _ = cell_cube(long, dv, layouts, agents)
    return cube, layouts, agents


def anova_table_numpy(cells: np.ndarray) -> pd.DataFrame:
    """Uncorrected two-way RM ANOVA from a (n, a, b) array: Source, SS, ddof1, ddof2, MS, F, p_unc, np2.

    The same sums of squares as pingouin and statsmodels' AnovaRM (checked in the tests), without
    pandas overhead, for power simulations.
    """
    n, a, b = cells.shape
    mu = cells.mean()
    m_s, m_a, m_b = cells.mean(axis=(1, 2)), cells.mean(axis=(0, 2)), cells.mean(axis=(0, 1))
    m_ab, m_as, m_bs = cells.mean(axis=0), cells.mean(axis=2), cells.mean(axis=1)
    ss_a = n * b * np.sum((m_a - mu) ** 2)
    ss_b = n * a * np.sum((m_b - mu) ** 2)
    ss_ab = n * np.sum((m_ab - m_a[:, None] - m_b[None, :] + mu) ** 2)
    ss_as = b * np.sum((m_as - m_s[:, None] - m_a[None, :] + mu) ** 2)
    ss_bs = a * np.sum((m_bs - m_s[:, None] - m_b[None, :] + mu) ** 2)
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
    ss_abs = np.sum(resid**2)
    ss = np.array([ss_a, ss_b, ss_ab])
    err = np.array([ss_as, ss_bs, ss_abs])
    d1 = np.array([a - 1, b - 1, (a - 1) * (b - 1)], dtype=float)
    d2 = d1 * (n - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        F = (ss / d1) / (err / d2)
        np2 = ss / (ss + err)
    return pd.DataFrame(
        {
            "Source": SOURCES,
            "SS": ss,
            "ddof1": d1,
            "ddof2": d2,
            "MS": ss / d1,
            "F": F,
            "p_unc": stats.f.sf(F, d1, d2),
            "np2": np2,
        }
    )


def _anova_table_pingouin(long: pd.DataFrame, dv: str) -> pd.DataFrame:
    with warnings.catch_warnings():  # a measure without variance gives NaN F; reported as null
        warnings.simplefilter("ignore", RuntimeWarning)
        aov = pg.rm_anova(data=long, dv=dv, within=[LAYOUT, AGENT], subject=SUBJECT, effsize="np2")
    aov = aov.rename(columns=_norm)[["Source", "SS", "ddof1", "ddof2", "MS", "F", "p_unc", "np2"]]
    return aov.assign(Source=list(SOURCES))


def rm_anova2(long: pd.DataFrame, dv: str, alpha: float = 0.05, engine: str = "pingouin") -> pd.DataFrame:
    """Two-way RM ANOVA of ``dv`` on a complete long table (participant, layout, agent, dv).

    F, degrees of freedom, uncorrected p and partial eta squared come from ``pingouin.rm_anova``
    (``engine="numpy"``: from :func:`anova_table_numpy`, the same numbers faster); epsilon, Mauchly's
    test and the GG-corrected p come from :mod:`mesh.analysis.sphericity` for all three effects.
    ``p`` is the p to report: ``p_GG_corr`` where Mauchly's test rejects sphericity, else ``p_unc``;
    ``ddof1_GG``/``ddof2_GG`` are the corrected degrees of freedom.
    """
    cells, _, _ = cell_array(long, dv)
    aov = anova_table_numpy(cells) if engine == "numpy" else _anova_table_pingouin(long, dv)
    return _with_sphericity(aov, cells, alpha)


def rm_anova2_cells(cells: np.ndarray, alpha: float = 0.05) -> pd.DataFrame:
    """:func:`rm_anova2` on a complete (n, a, b) array with the numpy engine (for simulations)."""
    return _with_sphericity(anova_table_numpy(cells), cells, alpha)


def _with_sphericity(aov: pd.DataFrame, cells: np.ndarray, alpha: float) -> pd.DataFrame:
    spher = two_way_sphericity(cells, alpha)
    rows = []
    for (_, row), key in zip(aov.iterrows(), ("A", "B", "A*B"), strict=True):
        s = spher[key]
        out = row.to_dict()
        out.update(
            eps=s.eps,
            sphericity=s.spherical,
            W_spher=s.W,
            p_spher=s.p,
            p_GG_corr=gg_corrected_p(row["F"], row["ddof1"], row["ddof2"], s.eps),
            ddof1_GG=row["ddof1"] * s.eps,
            ddof2_GG=row["ddof2"] * s.eps,
        )
        out["p"] = out["p_unc"] if s.spherical else out["p_GG_corr"]
        rows.append(out)
    return pd.DataFrame(rows)


def paired_t(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Two-sided paired t-test: (t, p, signed Cohen's d_av = mean(x-y) / sqrt((sd_x^2+sd_y^2)/2)).

    NaN t and p when the differences are constant (the statistic is undefined).
    """
    diff = x - y
    if np.allclose(diff, diff[0]):
        return float("nan"), float("nan"), float("nan")
    t, p = stats.ttest_rel(x, y)
    sd_av = np.sqrt((x.var(ddof=1) + y.var(ddof=1)) / 2)
    return float(t), float(p), float(diff.mean() / sd_av) if sd_av > 0 else float("nan")


def posthoc_by_layout(long: pd.DataFrame, dv: str) -> pd.DataFrame:
    """Paired t-tests between every pair of agents within each layout, Bonferroni-corrected over all
    the measure's comparisons (n_layouts x n_agent_pairs); ``cohen_d`` is signed (A - B)."""
    cells, layouts, agents = cell_array(long, dv)
    return posthoc_cells(cells, layouts, agents)


def posthoc_cells(cells: np.ndarray, layouts: list[str], agents: list[str]) -> pd.DataFrame:
    """:func:`posthoc_by_layout` on a complete (n, a, b) array with its level names."""
    rows = []
    for i, layout in enumerate(layouts):
        for (ja, a), (jb, b) in itertools.combinations(enumerate(agents), 2):
            x, y = cells[:, i, ja], cells[:, i, jb]
            t, p, d = paired_t(x, y)
            rows.append(
                dict(
                    layout=layout,
                    A=a,
                    B=b,
                    mean_A=x.mean(),
                    mean_B=y.mean(),
                    T=t,
                    dof=len(x) - 1,
                    p_unc=p,
                    cohen_d=d,
                    n=len(x),
                )
            )
    out = pd.DataFrame(rows)
    out["p_corr"] = np.minimum(out["p_unc"] * len(out), 1.0)  # Bonferroni; NaN stays NaN
    return out
