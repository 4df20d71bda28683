"""Entry points: :func:`analyze` (tidy tables -> report.md, CSV tables, figures, JSON-able dict) and
:func:`analyze_db` (the study database, through ``mesh.study.export.load_tidy``)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from mesh.analysis import figures as figs
from mesh.analysis.jsonable import jsonable
from mesh.analysis.markdown import render
from mesh.analysis.measures import DEFAULT_MEASURES, MEASURES
from mesh.analysis.pipeline import Results, run_analysis
from mesh.paths import atomic_write_text

ANOVA_KEYS = (
    "Source",
    "F",
    "ddof1",
    "ddof2",
    "p_unc",
    "p_GG_corr",
    "eps",
    "sphericity",
    "W_spher",
    "p_spher",
    "np2",
    "ddof1_GG",
    "ddof2_GG",
    "p",
)


def _stack(frames: dict[str, pd.DataFrame]) -> pd.DataFrame:
    return pd.concat(
        [f.assign(measure=m)[["measure", *f.columns]] for m, f in frames.items()], ignore_index=True
    )


def descriptives(res: Results) -> pd.DataFrame:
    """Mean, SD, median and n per (measure, layout, agent) over the participants in each ANOVA."""
    parts = []
    for m, long in res.cells.items():
        g = (
            long.groupby(["layout", "agent"], sort=False)[m]
            .agg(["mean", "std", "median", "count"])
            .reset_index()
        )
        parts.append(g.assign(measure=m))
    return pd.concat(parts, ignore_index=True)[
        ["measure", "layout", "agent", "mean", "std", "median", "count"]
    ]


def result_dict(res: Results, files: dict[str, str] | None = None) -> dict:
    """The JSON contract of :func:`analyze` (strict JSON: NaN becomes null)."""
    pref = {}
    if res.preference is not None:
        for _, r in res.preference.iterrows():
            pref[r["layout"]] = {
                "chi2": r["chi2"],
                "p": r["p"],
                "n": r["n"],
                "preferred": r["preferred"],
                "counts": {a: r[f"n_{a}"] for a in res.agents},
            }
    out = {
        "n_participants": res.n_participants,
        "n_included": len(res.exclusions.included),
        "exclusions": res.exclusions.counts,
        "layouts": res.layouts,
        "agents": res.agents,
        "alpha": res.alpha,
        "n_by_measure": {m: int(res.cells[m]["participant"].nunique()) for m in res.measures},
        "n_dropped_by_measure": res.n_dropped,
        "anova": {m: res.anova[m][list(ANOVA_KEYS)] for m in res.measures},
        "posthoc": {m: res.posthoc[m] for m in res.measures},
        "preference": pref,
        "cronbach_alpha": res.cronbach_alpha,
        "notes": res.notes,
        "files": files or {},
    }
    return jsonable(out)


def write_outputs(res: Results, out_dir: Path, figures: bool = True) -> dict[str, str]:
    """Write CSV tables, figures and report.md under ``out_dir``; returns name -> relative path."""
    out_dir = Path(out_dir)
    files: dict[str, str] = {}
    csvs = {
        "exclusions": res.exclusions.table,
        "anova": _stack(res.anova),
        "posthoc": _stack(res.posthoc),
        "descriptives": descriptives(res),
    }
    if res.preference is not None:
        csvs["preference"] = res.preference
    for name, frame in csvs.items():
        atomic_write_text(out_dir / f"{name}.csv", frame.to_csv(index=False))
        files[name] = f"{name}.csv"
    fig_paths: dict[str, str] = {}
    if figures:
        for m in res.measures:
            rel = f"figures/{m}.png"
            figs.measure_boxplot(
                res.cells[m], m, MEASURES[m][0], res.posthoc[m], res.layouts, res.agents, out_dir / rel
            )
            fig_paths[m] = rel
        if res.preference is not None:
            figs.preference_bars(res.preference, res.agents, out_dir / "figures/preference.png")
            fig_paths["preference"] = "figures/preference.png"
    atomic_write_text(out_dir / "report.md", render(res, fig_paths))
    files["report"] = "report.md"
    files.update({f"figure_{k}": v for k, v in fig_paths.items()})
    return files


def analyze(
    tables: dict[str, pd.DataFrame],
    out_dir: Path,
    *,
    measures: tuple[str, ...] = DEFAULT_MEASURES,
    alpha: float = 0.05,
    min_key_presses: int = 10,
    outlier_sd: float = 3.0,
    figures: bool = True,
) -> dict:
    """Analyse the tidy study tables; write report.md, CSVs, figures and result.json into ``out_dir``.

    Returns the JSON-able result (see docs/analysis.md). Raises :class:`AnalysisError` on unusable input.
    """
    res = run_analysis(
        tables, measures=measures, alpha=alpha, min_key_presses=min_key_presses, outlier_sd=outlier_sd
    )
    files = write_outputs(res, Path(out_dir), figures=figures)
    files["result"] = "result.json"
    result = result_dict(res, files)
    atomic_write_text(Path(out_dir) / "result.json", json.dumps(result, indent=2, allow_nan=False) + "\n")
    return result


def analyze_db(db_url: str, out_dir: Path, **kwargs) -> dict:
    """Load the tidy tables with ``mesh.study.export.load_tidy(db_url)`` and :func:`analyze` them."""
    from mesh.study.export import load_tidy

    return analyze(load_tidy(db_url), Path(out_dir), **kwargs)
