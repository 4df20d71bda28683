"""report.md rendering of :class:`mesh.analysis.pipeline.Results`."""

from __future__ import annotations

import math

import pandas as pd

from mesh.analysis.figures import stars
from mesh.analysis.measures import MEASURES
from mesh.analysis.pipeline import Results


def fmt_p(p: float | None) -> str:
    """APA-like p: 'p<0.001' or 'p=0.012' ('p=n/a' when undefined)."""
    if p is None or not math.isfinite(p):
        return "p=n/a"
    return "p<0.001" if p < 0.001 else f"p={p:.3f}"


def _num(x: float | None, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _df(x: float) -> str:
    return f"{x:.0f}" if float(x).is_integer() else f"{x:.2f}"


def effect_sentence(row: pd.Series) -> str:
    """'F(1,124)=23.285, p<0.001, eta_p^2=0.158' with GG-corrected dfs where sphericity failed."""
    d1, d2 = (row["ddof1"], row["ddof2"]) if row["sphericity"] else (row["ddof1_GG"], row["ddof2_GG"])
    return f"F({_df(d1)},{_df(d2)})={_num(row['F'])}, {fmt_p(row['p'])}, η²p={_num(row['np2'])}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + [
        "| " + " | ".join(r) + " |" for r in rows
    ]


def render(res: Results, figures: dict[str, str]) -> str:
    """The whole report as Markdown; ``figures`` maps measure (or 'preference') to a relative path."""
    exc = res.exclusions
    out = [
        "# MESH user study analysis",
        "",
        f"{res.n_participants} participants; {len(exc.included)} included after exclusions "
        f"({', '.join(f'{k}: {v}' for k, v in exc.counts.items())}).",
        f"Layouts: {', '.join(res.layouts)}. Agents: {', '.join(res.agents)}. α={res.alpha}.",
        f"Cronbach's α of the four fluency items: {_num(res.cronbach_alpha)}.",
        "",
        "Two-way repeated-measures ANOVA (layout × agent) per measure; Mauchly's test per effect and "
        "Greenhouse–Geisser correction where sphericity is rejected (the reported p and dfs are then corrected). "
        "Post-hoc: paired t-tests between agents within each layout, Bonferroni-corrected. "
        "Marks: * p<0.05, ** p<0.01, *** p<0.001.",
        "",
    ]
    for m in res.measures:
        label = MEASURES[m][0]
        out += [f"## {label} (`{m}`)", ""]
        n = res.cells[m]["participant"].nunique()
        out.append(
            f"n={n} participants"
            + (f" ({res.n_dropped[m]} dropped for missing cells)." if res.n_dropped[m] else ".")
        )
        out.append("")
        rows = []
        for _, r in res.anova[m].iterrows():
            rows.append(
                [
                    str(r["Source"]),
                    effect_sentence(r),
                    _num(r["eps"]),
                    _num(r["p_spher"]),
                    "yes" if r["sphericity"] else "no",
                ]
            )
        out += _table(["Effect", "Test", "GG ε", "Mauchly p", "Sphericity"], rows) + [""]
        rows = []
        for _, r in res.posthoc[m].iterrows():
            rows.append(
                [
                    r["layout"],
                    f"{r['A']} vs {r['B']}",
                    f"{_num(r['mean_A'], 2)} vs {_num(r['mean_B'], 2)}",
                    f"t({r['dof']:.0f})={_num(r['T'])}",
                    fmt_p(r["p_corr"]),
                    stars(r["p_corr"]),
                ]
            )
        out += _table(["Layout", "Agents", "Means", "t", "Bonferroni p", ""], rows) + [""]
        if not res.posthoc[m]["interaction_significant"].iloc[0]:
            out += [
                "The layout × agent interaction is not significant, so (as in the paper) these per-layout "
                "post-hoc tests are shown for completeness only.",
                "",
            ]
        if m in figures:
            out += [f"![{label}]({figures[m]})", ""]
    out += ["## Preference", ""]
    if res.preference is None:
        out += ["No preference answers.", ""]
    else:
        rows = [
            [
                r["layout"],
                ", ".join(f"{a}: {r[f'n_{a}']}" for a in res.agents),
                f"χ²={_num(r['chi2'])}",
                fmt_p(r["p"]),
                ("-" if pd.isna(r["preferred"]) else str(r["preferred"]))
                + (" " + stars(r["p"]) if stars(r["p"]) else ""),
            ]
            for _, r in res.preference.iterrows()
        ]
        out += _table(["Layout", "Counts", "χ² (uniform)", "p", "Preferred"], rows) + [""]
        if "preference" in figures:
            out += [f"![Preference]({figures['preference']})", ""]
    if res.notes:
        out += ["## Notes", ""] + [f"- {n}" for n in res.notes] + [""]
    return "\n".join(out)
