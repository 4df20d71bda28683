"""Analyse a paper-like synthetic study (no database needed): the report, its tables and figures.

Runs the whole analysis of :mod:`mesh.analysis.report` on :func:`mesh.analysis.synthetic.demo_study`,
before a study server exists (``benchmarks/results/analysis_example`` was made this way); with a database use
``mesh study analyze --db URL --out DIR`` instead. The analysis options are the same as
``mesh study analyze``'s.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from mesh.analysis.options import AnalysisOptions
from mesh.analysis.report import analyze
from mesh.analysis.synthetic import demo_study
from mesh.errors import MeshError
from mesh.experiments import ConfigError


@dataclass
class Config:
    """The synthetic study, where its report goes, and the analysis choices."""

    synthetic: int = field(metadata={"help": "Number of completing participants."})
    out: Path = field(metadata={"help": "Output folder (report.md, CSVs, figures/)."})
    seed: int = field(default=0, metadata={"help": "Random seed of the synthetic study."})
    json: bool = field(default=False, metadata={"help": "Print the result as JSON."})
    no_figures: bool = field(default=False, metadata={"help": "Skip the PNG figures (faster)."})
    alpha: float = field(default=AnalysisOptions.alpha, metadata={"help": "Significance level."})
    gg: str = field(default=AnalysisOptions.gg, metadata={
        "help": "Greenhouse-Geisser correction: mauchly (where Mauchly's test rejects sphericity), always or never."})
    mauchly: str = field(default=AnalysisOptions.mauchly, metadata={
        "help": "Mauchly's chi-square approximation: second-order (R's mauchly.test) or first-order (SPSS)."})
    key_press_stat: str = field(default=AnalysisOptions.key_press_stat, metadata={
        "help": "The 3-SD key-press outlier rule on each participant's mean key presses per round, or their total."})
    eta_squared: str = field(default=AnalysisOptions.eta_squared, metadata={
        "help": "The eta squared report.md prints: partial (the paper's), generalized or classical."})

    def __post_init__(self) -> None:
        try:
            self.options()
        except MeshError as err:
            raise ConfigError(str(err)) from None

    def options(self) -> AnalysisOptions:
        """The analysis choices."""
        return AnalysisOptions(alpha=self.alpha, gg=self.gg, mauchly=self.mauchly,
                               key_press_stat=self.key_press_stat, eta_squared=self.eta_squared)


def main(config: Config) -> int:
    """Analyse the synthetic study and print where the report went (or the result as JSON)."""
    source = {"kind": "synthetic study",
              "location": f"mesh.analysis.synthetic.demo_study({config.synthetic}, seed={config.seed})"}
    result = analyze(demo_study(config.synthetic, config.seed), config.out, figures=not config.no_figures,
                     source=source, options=config.options())
    if config.json:
        print(json.dumps(result, indent=2, allow_nan=False))
    else:
        print(f"{result['n_included']}/{result['n_participants']} participants analysed; "
              f"report: {config.out / 'report.md'}")
    return 0


__all__ = ["Config", "main"]
