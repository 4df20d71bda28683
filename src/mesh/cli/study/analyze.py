"""``mesh study analyze``: the paper's statistics of a study database."""

from __future__ import annotations

from pathlib import Path

import typer

from mesh.cli.lazy import call


def analyze(
    db: str | None = typer.Option(None, "--db", help="Database URL (default: $MESH_CACHE/study/study.db, "
                                  "where mesh study serve stores)."),
    out: Path = typer.Option(Path("study-analysis"), "--out", help="Folder for the report."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    alpha: float = typer.Option(0.05, "--alpha", help="Significance level."),
    gg: str = typer.Option("mauchly", "--gg", help="Greenhouse-Geisser correction: mauchly (where Mauchly's "
                           "test rejects sphericity, the paper's), always or never."),
    mauchly: str = typer.Option("second-order", "--mauchly", help="Mauchly's chi-square approximation: "
                                "second-order (R's mauchly.test) or first-order (SPSS)."),
    key_press_stat: str = typer.Option("mean", "--key-press-stat", help="The 3-SD key-press outlier rule on each "
                                       "participant's mean key presses per round, or their total."),
    eta_squared: str = typer.Option("partial", "--eta-squared", help="The eta squared report.md prints: partial "
                                    "(the paper's), generalized or classical (all three are in the JSON/CSV)."),
    config: Path | None = typer.Option(None, "--config", help="The study.toml the data were collected with: "
                                       "its digest goes into the report's provenance."),
    include_out_of_design: bool = typer.Option(False, "--include-out-of-design", help="Also analyse finishers "
                                               "who do not own a counterbalancing slot (listed either way)."),
) -> None:
    """The paper's analysis of the study data (exclusions, ANOVAs, preferences, fluency)."""
    call("mesh.cli.actions.study_analyze:analyze", **locals())
