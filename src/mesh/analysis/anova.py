"""Two-way (layout x agent) repeated-measures ANOVA with sphericity correction, and per-layout
paired post-hoc tests with Bonferroni correction."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pingouin as pg

from mesh.analysis.sphericity import gg_corrected_p, two_way_sphericity

SUBJECT, LAYOUT, AGENT = "participant", "layout", "agent"


def _norm(col: str) -> str:
    """pingouin < 0.7 names columns 'p-unc', 'p-GG-corr'; >= 0.7 'p_unc', 'p_GG_corr'."""
    return col.replace("-", "_")


def cell_array(long: pd.DataFrame, dv: str) -> tuple[np.ndarray, list[str], list[str]]:
    """(n_subjects, n_layouts, n_agents) array of a complete long table, with the level orders."""
    layouts = list(dict.fromkeys(long[LAYOUT]))
    agents = list(dict.fromkeys(long[AGENT]))
    wide = long.pivot_table(index=SUBJECT, columns=[LAYOUT, AGENT], values=dv, aggfunc="mean")
    wide = wide.reindex(columns=pd.MultiIndex.from_product([layouts, agents]))
    return wide.to_numpy().reshape(len(wide), len(layouts), len(agents)), layouts, agents


def rm_anova2(long: pd.DataFrame, dv: str, alpha: float = 0.05) -> pd.DataFrame:
    """Two-way RM ANOVA of ``dv`` on a complete long table (participant, layout, agent, dv).

    F, degrees of freedom, uncorrected p and partial eta squared come from ``pingouin.rm_anova``;
    epsilon, Mauchly's test and the GG-corrected p come from :mod:`mesh.analysis.sphericity` for all
    three effects. ``p`` is the p to report: ``p_GG_corr`` where Mauchly's test rejects sphericity,
    else ``p_unc``; ``ddof1_GG``/``ddof2_GG`` are the corrected degrees of freedom.
    """
    aov = pg.rm_anova(data=long, dv=dv, within=[LAYOUT, AGENT], subject=SUBJECT, effsize="np2")
    aov = aov.rename(columns=_norm)[["Source", "SS", "ddof1", "ddof2", "MS", "F", "p_unc", "np2"]]
    cells, _, _ = cell_array(long, dv)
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


def posthoc_by_layout(long: pd.DataFrame, dv: str) -> pd.DataFrame:
    """Paired t-tests between every pair of agents within each layout, Bonferroni-corrected over all
    the measure's comparisons (n_layouts x n_agent_pairs); ``cohen_d`` is signed (A - B)."""
    _, layouts, agents = cell_array(long, dv)
    rows = []
    for layout in layouts:
        sub = long[long[LAYOUT] == layout].pivot_table(index=SUBJECT, columns=AGENT, values=dv, aggfunc="mean")
        for a, b in itertools.combinations(agents, 2):
            x, y = sub[a].to_numpy(), sub[b].to_numpy()
            if np.allclose(x - y, (x - y)[0]):  # constant differences: the t statistic is undefined
                t, dof, p, d = float("nan"), float(len(x) - 1), float("nan"), float("nan")
            else:
                res = pg.ttest(x, y, paired=True).rename(columns=_norm).iloc[0]
                t, dof, p = float(res["T"]), float(res["dof"]), float(res["p_val"])
                d = float(res["cohen_d"]) * (1 if x.mean() >= y.mean() else -1)
            rows.append(
                dict(layout=layout, A=a, B=b, mean_A=x.mean(), mean_B=y.mean(), T=t, dof=dof, p_unc=p, cohen_d=d, n=len(x))
            )
    out = pd.DataFrame(rows)
    out["p_corr"] = np.minimum(out["p_unc"] * len(out), 1.0)  # Bonferroni; NaN stays NaN
    return out
