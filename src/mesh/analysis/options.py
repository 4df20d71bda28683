"""The analysis choices a report depends on, with the paper's defaults; every report lists them."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from mesh.analysis.errors import AnalysisError
from mesh.analysis.sphericity import MAUCHLY_APPROXIMATIONS

#: When the Greenhouse-Geisser correction is applied to the reported p and dfs.
GG_RULES: tuple[str, ...] = ("mauchly", "always", "never")
#: Which per-participant key-press statistic the 3-SD outlier rule standardises (after a square root).
KEY_PRESS_STATS: tuple[str, ...] = ("mean", "total")
#: The eta squared that report.md prints (all three are in the JSON and CSV).
ETA_SQUARED_KINDS: tuple[str, ...] = ("partial", "generalized", "classical")
ETA_SQUARED_SYMBOLS = {"partial": "η²p", "generalized": "η²G", "classical": "η²"}
ETA_SQUARED_COLUMNS = {"partial": "np2", "generalized": "ng2", "classical": "n2"}


@dataclass(frozen=True)
class AnalysisOptions:
    """Choices of :func:`mesh.analysis.pipeline.run_analysis`; the defaults follow the paper (§VII).

    - ``alpha``: significance level (0.05).
    - ``min_key_presses``: exclusion rule 2, fewest key presses in any round (10).
    - ``outlier_sd``: exclusion rule 3, SDs from the mean of sqrt(key presses) (3).
    - ``key_press_stat``: rule 3 on each participant's ``"mean"`` key presses per round (default:
      keeps a participant with a missing round comparable) or ``"total"``.
    - ``gg``: Greenhouse-Geisser correction ``"mauchly"`` (where Mauchly's test rejects, as the
      paper), ``"always"`` or ``"never"``.
    - ``mauchly``: Mauchly's chi-square approximation, ``"second-order"`` (R's ``mauchly.test``,
      pingouin >= 0.7) or ``"first-order"`` (SPSS).
    - ``eta_squared``: the η² printed in report.md: ``"partial"`` (the paper's η², e.g.
      F(1,124)=23.285 with η²=0.158), ``"generalized"`` or ``"classical"``.
    - ``ci_level``: confidence level of the Cohen's d_av intervals (0.95).
    - ``include_out_of_design``: also analyse completed participants who do not own a
      counterbalancing slot (default False: the in-design finishers only; the others are listed).
    """

    alpha: float = 0.05
    min_key_presses: int = 10
    outlier_sd: float = 3.0
    key_press_stat: str = "mean"
    gg: str = "mauchly"
    mauchly: str = "second-order"
    eta_squared: str = "partial"
    ci_level: float = 0.95
    include_out_of_design: bool = False

    def __post_init__(self) -> None:
        for name, allowed in (
            ("key_press_stat", KEY_PRESS_STATS),
            ("gg", GG_RULES),
            ("mauchly", MAUCHLY_APPROXIMATIONS),
            ("eta_squared", ETA_SQUARED_KINDS),
        ):
            if getattr(self, name) not in allowed:
                raise AnalysisError(
                    f"The option {name}={getattr(self, name)!r} is not one of {', '.join(allowed)}."
                )
        for name in ("alpha", "ci_level"):
            if not 0 < getattr(self, name) < 1:
                raise AnalysisError(f"The option {name} must lie strictly between 0 and 1.")

    def as_dict(self) -> dict:
        """The options as a plain dict (``result.json``'s ``options``)."""
        return asdict(self)

    def describe(self) -> list[str]:
        """One readable line per option, for report.md."""
        gg = {
            "mauchly": "applied where Mauchly's test rejects sphericity (p < α)",
            "always": "always applied",
            "never": "never applied (uncorrected p and dfs)",
        }[self.gg]
        mauchly = {
            "second-order": "R's mauchly.test χ² approximation with the second-order term (k = cells)",
            "first-order": "first-order χ² approximation (as SPSS)",
        }[self.mauchly]
        return [
            f"α = {self.alpha}",
            f"exclusion: fewer than {self.min_key_presses} key presses in any round; "
            f"|z| > {self.outlier_sd:g} of √({self.key_press_stat} key presses"
            f"{' per round' if self.key_press_stat == 'mean' else ' over all rounds'})",
            f"Greenhouse–Geisser correction: {gg} (`gg={self.gg}`)",
            f"Mauchly's test: {mauchly} (`mauchly={self.mauchly}`)",
            f"effect size printed: {ETA_SQUARED_SYMBOLS[self.eta_squared]} ({self.eta_squared} η²; "
            "all three kinds are in anova.csv and result.json)",
            f"Cohen's d_av with {self.ci_level:.0%} confidence intervals",
            "participants analysed: "
            + ("every finisher, whether or not they own a counterbalancing slot (`include_out_of_design`)"
               if self.include_out_of_design else "the in-design finishers (slot owners); the others are listed"),
        ]
