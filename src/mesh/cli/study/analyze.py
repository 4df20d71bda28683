"""``mesh study analyze``: the paper's statistics of a study database."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from mesh.cli.options import choice
from mesh.cli.outputs import check_existing_database, check_output
from mesh.cli.progress import loading, progress, quiet_for


def analyze(
    db: str | None = typer.Option(None, "--db", help="Database URL (default: $MESH_CACHE/study/study.db, "
                                  "where mesh study serve stores)."),
    out: Path = typer.Option(Path("study-analysis"), "--out", help="Folder for the report."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    alpha: float = typer.Option(0.05, "--alpha", help="Significance level."),
    gg: str = typer.Option("mauchly", "--gg", callback=choice("mauchly", "always", "never"), help="Greenhouse-Geisser correction: mauchly (where Mauchly's "
                           "test rejects sphericity, the paper's), always or never."),
    mauchly: str = typer.Option("second-order", "--mauchly", callback=choice("second-order", "first-order"), help="Mauchly's chi-square approximation: "
                                "second-order (R's mauchly.test) or first-order (SPSS)."),
    key_press_stat: str = typer.Option("mean", "--key-press-stat", callback=choice("mean", "total"), help="The 3-SD key-press outlier rule on each "
                                       "participant's mean key presses per round, or their total."),
    eta_squared: str = typer.Option("partial", "--eta-squared", callback=choice("partial", "generalized", "classical"),
                                    help="The eta squared report.md prints: partial "
                                    "(the paper's), generalized or classical (all three are in the JSON/CSV)."),
    config: Path | None = typer.Option(None, "--config", exists=True, dir_okay=False, help="The study.toml the data were collected with: "
                                       "its digest goes into the report's provenance."),
    include_out_of_design: bool = typer.Option(False, "--include-out-of-design", help="Also analyse finishers "
                                               "who do not own a counterbalancing slot (listed either way)."),
) -> None:
    """The paper's analysis of the study data (exclusions, ANOVAs, preferences, fluency)."""
    if not 0 < alpha < 1:
        raise typer.BadParameter("a significance level lies strictly between 0 and 1.", param_hint="'--alpha'")
    from mesh.study.locations import default_study_db  # noqa: PLC0415  the study floor's paths (light)

    given, db = db is not None, db or default_study_db()
    check_existing_database(db, given)
    check_output(out, "--out", kind="dir")
    with loading("mesh study analyze", quiet=quiet_for(as_json)):
        from mesh.analysis.options import AnalysisOptions  # noqa: PLC0415  heavy: the analysis floor
        from mesh.analysis.report import analyze_db  # noqa: PLC0415  heavy: statsmodels, SQLAlchemy
        from mesh.provenance import file_digest  # noqa: PLC0415  beside the others
    options = AnalysisOptions(alpha=alpha, gg=gg, mauchly=mauchly, key_press_stat=key_press_stat,
                              eta_squared=eta_squared, include_out_of_design=include_out_of_design)
    digests = {}
    if config is not None:
        digests["study_config"] = file_digest(config)
    with progress(f"analysing {db}", quiet=quiet_for(as_json)):
        result = analyze_db(db, out, options=options, digests=digests)
    if as_json:
        typer.echo(json.dumps(result, default=str))
    else:
        bal = result.get("balance")
        if bal is not None:
            off = [f for f, ok in bal["balanced"].items() if not ok]
            typer.echo(f"{bal['participants']} participants analysed: "
                       + ("balanced in every cell family" if not off else "unbalanced in " + ", ".join(off)))
        if result.get("out_of_design"):
            typer.echo(f"{len(result['out_of_design'])} finisher(s) without a slot of their own not analysed "
                       f"(--include-out-of-design adds them): {', '.join(result['out_of_design'])}")
        typer.echo(f"analysis written to {out}")
