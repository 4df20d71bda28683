"""Two-way (layout x agent) repeated-measures ANOVA with sphericity correction, and per-layout
paired post-hoc tests with Bonferroni correction."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pandas as pd
import pingouin as pg
from scipy import stats

from mesh.analysis.effects import d_av, d_av_ci, eta_squared, sums_of_squares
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
    sums = sums_of_squares(cells)
    ss = np.array([sums["A"], sums["B"], sums["AB"]])
    err = np.array([sums["AS"], sums["BS"], sums["ABS"]])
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


def rm_anova2(
    long: pd.DataFrame,
    dv: str,
    alpha: float = 0.05,
    engine: str = "pingouin",
    *,
    gg: str = "mauchly",
    mauchly: str = "second-order",
) -> pd.DataFrame:
    """Two-way RM ANOVA of ``dv`` on a complete long table (participant, layout, agent, dv).

    F, degrees of freedom, uncorrected p and partial eta squared come from ``pingouin.rm_anova``
    (``engine="numpy"``: from :func:`anova_table_numpy`, the same numbers faster); classical and
    generalized eta squared (``n2``, ``ng2``) from :func:`mesh.analysis.effects.eta_squared`;
    epsilon, Mauchly's test (``mauchly``: its chi-square approximation) and the GG-corrected p from
    :mod:`mesh.analysis.sphericity` for all three effects. ``p`` is the p to report: ``p_GG_corr``
    where ``gg_applied``, else ``p_unc``. ``gg``: ``"mauchly"`` applies the correction where
    Mauchly's test rejects sphericity (the paper), ``"always"`` or ``"never"``.
    ``ddof1_GG``/``ddof2_GG`` are the corrected degrees of freedom.
    """
    cells, _, _ = cell_array(long, dv)
    aov = anova_table_numpy(cells) if engine == "numpy" else _anova_table_pingouin(long, dv)
    return _with_sphericity(aov, cells, alpha, gg, mauchly)


def rm_anova2_cells(
    cells: np.ndarray, alpha: float = 0.05, *, gg: str = "mauchly", mauchly: str = "second-order"
) -> pd.DataFrame:
    """:func:`rm_anova2` on a complete (n, a, b) array with the numpy engine (for simulations)."""
    return _with_sphericity(anova_table_numpy(cells), cells, alpha, gg, mauchly)


def _with_sphericity(
    aov: pd.DataFrame, cells: np.ndarray, alpha: float, gg: str, mauchly: str
) -> pd.DataFrame:
    if gg not in ("mauchly", "always", "never"):
        raise ValueError(f"gg must be 'mauchly', 'always' or 'never', not {gg!r}")
    spher = two_way_sphericity(cells, alpha, mauchly)
    eta = eta_squared(cells)
    rows = []
    for (i, row), key in zip(aov.iterrows(), ("A", "B", "A*B"), strict=True):
        s = spher[key]
        out = row.to_dict()
        out.update(
            n2=eta["n2"].iloc[i],
            ng2=eta["ng2"].iloc[i],
            eps=s.eps,
            sphericity=s.spherical,
            W_spher=s.W,
            p_spher=s.p,
            p_GG_corr=gg_corrected_p(row["F"], row["ddof1"], row["ddof2"], s.eps),
            ddof1_GG=row["ddof1"] * s.eps,
            ddof2_GG=row["ddof2"] * s.eps,
        )
        out["gg_applied"] = gg == "always" or (gg == "mauchly" and not s.spherical)
        out["p"] = out["p_GG_corr"] if out["gg_applied"] else out["p_unc"]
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
    return float(t), float(p), d_av(x, y)


def posthoc_by_layout(long: pd.DataFrame, dv: str, ci_level: float | None = None) -> pd.DataFrame:
    """Paired t-tests between every pair of agents within each layout, Bonferroni-corrected over all
    the measure's comparisons (n_layouts x n_agent_pairs); ``cohen_d`` is d_av, signed (A - B),
    with ``cohen_d_ci_low``/``cohen_d_ci_high`` at ``ci_level`` when given
    (:func:`mesh.analysis.effects.d_av_ci`)."""
    cells, layouts, agents = cell_array(long, dv)
    return posthoc_cells(cells, layouts, agents, ci_level)


def posthoc_cells(
    cells: np.ndarray, layouts: list[str], agents: list[str], ci_level: float | None = None
) -> pd.DataFrame:
    """:func:`posthoc_by_layout` on a complete (n, a, b) array with its level names."""
    rows = []
    for i, layout in enumerate(layouts):
        for (ja, a), (jb, b) in itertools.combinations(enumerate(agents), 2):
            x, y = cells[:, i, ja], cells[:, i, jb]
            t, p, d = paired_t(x, y)
            ci = d_av_ci(x, y, ci_level) if ci_level is not None else None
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
                    **({"cohen_d_ci_low": ci[0], "cohen_d_ci_high": ci[1]} if ci is not None else {}),
                )
            )
    out = pd.DataFrame(rows)
    out["p_corr"] = np.minimum(out["p_unc"] * len(out), 1.0)  # Bonferroni; NaN stays NaN
    return out
