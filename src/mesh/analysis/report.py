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
from mesh.analysis.options import AnalysisOptions
from mesh.analysis.pipeline import Results, run_analysis
from mesh.paths import atomic_write_text
from mesh.provenance import build_provenance, database_source, digest
from mesh.study.export import load_tidy

#: The ``source`` of the provenance block when :func:`analyze` is given tables directly.
TABLES_SOURCE = {"kind": "tidy tables", "location": "passed to mesh.analysis.report.analyze"}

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
    "n2",
    "np2",
    "ng2",
    "gg_applied",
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


def _table_digest(tables: dict[str, pd.DataFrame]) -> str:
    """Digest of the tidy tables' content (CSV text of each table, in a fixed order)."""
    return digest({k: tables[k].to_csv(index=False) for k in sorted(tables) if tables[k] is not None})


def study_provenance(
    res: Results,
    tables: dict[str, pd.DataFrame],
    source: dict[str, str] | None = None,
    digests: dict[str, str] | None = None,
) -> dict:
    """The provenance block of a study report: ``source`` (default :data:`TABLES_SOURCE`), the
    counts read, digests of the data, the design (layouts, agents, condition orders) and the
    options, plus any ``digests`` given; simulated when any participant is."""
    orders = sorted(set(tables["participants"]["condition_order"].astype(str)))
    all_digests = {
        "data": _table_digest(tables),
        "design": digest({"layouts": res.layouts, "agents": res.agents, "condition_orders": orders}),
        "analysis_options": digest(res.options.as_dict()),
        **(digests or {}),
    }
    return build_provenance(
        source or TABLES_SOURCE, res.counts, digests=all_digests, n_simulated=res.n_simulated
    )


def result_dict(res: Results, files: dict[str, str] | None = None, provenance: dict | None = None) -> dict:
    """The JSON contract of :func:`analyze` (strict JSON: NaN becomes null)."""
    pref = {}
    if res.preference is not None:
        for _, r in res.preference.iterrows():
            pref[r["layout"]] = {
                "chi2": r["chi2"],
                "df": r["df"],
                "p": r["p"],
                "p_binom": r["p_binom"],
                "n": r["n"],
                "preferred": r["preferred"],
                "counts": {a: r[f"n_{a}"] for a in res.agents},
            }
    out = {
        "provenance": provenance or {},
        "options": res.options.as_dict(),
        "n_participants": res.n_participants,
        "n_included": len(res.exclusions.included),
        "exclusions": res.exclusions.counts,
        "out_of_design": res.exclusions.table.loc[
            res.exclusions.table["excluded_by"] == "out_of_design", "participant"].tolist(),
        "balance": res.balance,
        "layouts": res.layouts,
        "agents": res.agents,
        "alpha": res.alpha,
        "n_by_measure": {m: int(res.cells[m]["participant"].nunique()) for m in res.measures},
        "n_dropped_by_measure": res.n_dropped,
        "anova": {m: res.anova[m][list(ANOVA_KEYS)] for m in res.measures},
        "posthoc": {m: res.posthoc[m] for m in res.measures},
        "preference": pref,
        "preference_by_participant": res.majority,
        "cronbach_alpha": res.cronbach_alpha,
        "notes": res.notes,
        "files": files or {},
    }
    return jsonable(out)


def write_outputs(
    res: Results, out_dir: Path, figures: bool = True, provenance: dict | None = None
) -> dict[str, str]:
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
        csvs["preference_participants"] = res.majorities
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
    atomic_write_text(out_dir / "report.md", render(res, fig_paths, provenance))
    files["report"] = "report.md"
    files.update({f"figure_{k}": v for k, v in fig_paths.items()})
    return files


def analyze(
    tables: dict[str, pd.DataFrame],
    out_dir: Path,
    *,
    measures: tuple[str, ...] = DEFAULT_MEASURES,
    options: AnalysisOptions | None = None,
    figures: bool = True,
    source: dict[str, str] | None = None,
    digests: dict[str, str] | None = None,
    **overrides,
) -> dict:
    """Analyse the tidy study tables; write report.md, CSVs, figures and result.json into ``out_dir``.

    ``options`` (default: the paper's, :class:`AnalysisOptions`) and ``overrides`` of its fields
    (e.g. ``alpha=0.01``, ``gg="always"``) set the choices; ``source`` and ``digests`` go into the
    provenance block (:func:`study_provenance`). Returns the JSON-able result (see
    docs/analysis.md). Raises :class:`AnalysisError` on unusable input.
    """
    res = run_analysis(tables, measures=measures, options=options, **overrides)
    prov = study_provenance(res, tables, source, digests)
    files = write_outputs(res, Path(out_dir), figures=figures, provenance=prov)
    files["result"] = "result.json"
    result = result_dict(res, files, prov)
    atomic_write_text(Path(out_dir) / "result.json", json.dumps(result, indent=2, allow_nan=False) + "\n")
    return result


def analyze_db(db_url: str, out_dir: Path, **kwargs) -> dict:
    """Load the tidy tables with ``mesh.study.export.load_tidy(db_url)`` and :func:`analyze` them
    (the provenance names the database, without credentials)."""
    kwargs.setdefault("source", database_source(db_url))
    return analyze(load_tidy(db_url), Path(out_dir), **kwargs)
