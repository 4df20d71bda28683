"""report.md rendering of :class:`mesh.analysis.pipeline.Results`."""

from __future__ import annotations

import math

import pandas as pd

from mesh.analysis.balance import balance_sentence
from mesh.analysis.figures import stars
from mesh.analysis.measures import MEASURES
from mesh.analysis.options import ETA_SQUARED_COLUMNS, ETA_SQUARED_SYMBOLS
from mesh.analysis.pipeline import Results
from mesh.provenance import provenance_markdown


def fmt_p(p: float | None) -> str:
    """APA-like p: 'p<0.001' or 'p=0.012' ('p=n/a' when undefined)."""
    if p is None or not math.isfinite(p):
        return "p=n/a"
    return "p<0.001" if p < 0.001 else f"p={p:.3f}"


def _num(x: float | None, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _df(x: float) -> str:
    return f"{x:.0f}" if float(x).is_integer() else f"{x:.2f}"


def effect_sentence(row: pd.Series, eta: str = "partial") -> str:
    """'F(1,124)=23.285, p<0.001, η²p=0.158' with GG-corrected dfs where the correction was applied
    (``gg_applied``); ``eta`` names the η² printed (partial, generalized or classical)."""
    gg = row["gg_applied"] if "gg_applied" in row else not row["sphericity"]
    d1, d2 = (row["ddof1_GG"], row["ddof2_GG"]) if gg else (row["ddof1"], row["ddof2"])
    es = f"{ETA_SQUARED_SYMBOLS[eta]}={_num(row[ETA_SQUARED_COLUMNS[eta]])}"
    return f"F({_df(d1)},{_df(d2)})={_num(row['F'])}, {fmt_p(row['p'])}, {es}"


def chi2_sentence(row: pd.Series) -> str:
    """'χ²(1, N=125)=17.670' for a preference row."""
    return f"χ²({row['df']:.0f}, N={row['n']:.0f})={_num(row['chi2'])}"


def d_sentence(row: pd.Series) -> str:
    """'0.68 [0.47, 0.88]': d_av and its interval (when computed)."""
    d = _num(row["cohen_d"], 2)
    if "cohen_d_ci_low" not in row:
        return d
    return f"{d} [{_num(row['cohen_d_ci_low'], 2)}, {_num(row['cohen_d_ci_high'], 2)}]"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + [
        "| " + " | ".join(r) + " |" for r in rows
    ]


_GG_TEXT = {
    "mauchly": "Greenhouse–Geisser correction where Mauchly's test rejects sphericity",
    "always": "Greenhouse–Geisser correction for every effect",
    "never": "no Greenhouse–Geisser correction",
}


def render(res: Results, figures: dict[str, str], provenance: dict | None = None) -> str:
    """The whole report as Markdown, the provenance block first; ``figures`` maps measure (or
    'preference') to a relative path."""
    exc = res.exclusions
    opts = res.options
    eta = opts.eta_squared
    out = ["# MESH user study analysis", ""]
    if provenance:
        out += provenance_markdown(provenance).splitlines()
    out += ["## Options in force", ""] + [f"- {line}" for line in opts.describe()] + [""]
    out += [
        "## Summary",
        "",
        f"{res.n_participants} participants; {len(exc.included)} included after exclusions "
        f"({', '.join(f'{k}: {v}' for k, v in exc.counts.items())}).",
        f"Layouts: {', '.join(res.layouts)}. Agents: {', '.join(res.agents)}. α={res.alpha}.",
        balance_sentence(res.balance),
        f"Cronbach's α of the four fluency items: {_num(res.cronbach_alpha)}.",
        "",
        f"Two-way repeated-measures ANOVA (layout × agent) per measure; Mauchly's test per effect and "
        f"{_GG_TEXT[opts.gg]} (where applied, the reported p and dfs are corrected). "
        f"Effect size: {ETA_SQUARED_SYMBOLS[eta]} = {eta} η² (classical, partial and generalized η² "
        "are all in anova.csv and result.json). "
        f"Post-hoc: paired t-tests between agents within each layout, Bonferroni-corrected, with Cohen's "
        f"d_av (A − B) and its {opts.ci_level:.0%} confidence interval. "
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
                    effect_sentence(r, eta),
                    _num(r["eps"]),
                    _num(r["p_spher"]),
                    "yes" if r["sphericity"] else "no",
                    "yes" if r["gg_applied"] else "no",
                ]
            )
        out += _table(["Effect", "Test", "GG ε", "Mauchly p", "Sphericity", "GG applied"], rows) + [""]
        rows = []
        for _, r in res.posthoc[m].iterrows():
            rows.append(
                [
                    r["layout"],
                    f"{r['A']} vs {r['B']}",
                    f"{_num(r['mean_A'], 2)} vs {_num(r['mean_B'], 2)}",
                    f"t({r['dof']:.0f})={_num(r['T'])}",
                    fmt_p(r["p_corr"]),
                    d_sentence(r),
                    stars(r["p_corr"]),
                ]
            )
        ci = f"d_av [{opts.ci_level:.0%} CI]"
        out += _table(["Layout", "Agents", "Means", "t", "Bonferroni p", ci, ""], rows) + [""]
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
                chi2_sentence(r),
                fmt_p(r["p"]),
                fmt_p(r["p_binom"]),
                ("-" if pd.isna(r["preferred"]) else str(r["preferred"]))
                + (" " + stars(r["p"]) if stars(r["p"]) else ""),
            ]
            for _, r in res.preference.iterrows()
        ]
        out += _table(["Layout", "Counts", "χ² (uniform)", "p", "Exact binomial p", "Preferred"], rows) + [""]
        out += [_majority_sentence(res), ""]
        if "preference" in figures:
            out += [f"![Preference]({figures['preference']})", ""]
    if res.notes:
        out += ["## Notes", ""] + [f"- {n}" for n in res.notes] + [""]
    return "\n".join(out)


def _majority_sentence(res: Results) -> str:
    """The per-participant preference: who preferred each agent in most layouts, with the binomial test."""
    m = res.majority
    counts = ", ".join(f"{a} {m['counts'][a]}" for a in res.agents)
    k = len(res.agents)
    if k == 2:
        test = f"exact binomial test against 1/2: {fmt_p(m['p_binom'][res.agents[0]])}"
    else:
        test = (
            "exact binomial tests against 1/"
            + f"{k}: "
            + ", ".join(f"{a} {fmt_p(m['p_binom'][a])}" for a in res.agents)
        )
    return (
        f"Per participant (the agent each one preferred in most of the layouts they answered): {counts}; "
        f"{m['tied']} tied (left out; {m['n_decided']} of {m['n_participants']} decided); {test}."
    )
