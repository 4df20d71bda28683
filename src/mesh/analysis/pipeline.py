"""The analysis itself, without file output: exclusions, measures, ANOVAs, post-hocs, preference."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import pandas as pd

from mesh.analysis.anova import posthoc_cells, rm_anova2
from mesh.analysis.balance import design_balance
from mesh.analysis.errors import AnalysisError
from mesh.analysis.exclusions import Exclusions, apply_exclusions
from mesh.analysis.measures import DEFAULT_MEASURES, MEASURES, add_subjective, cell_data, cronbach_alpha
from mesh.analysis.options import AnalysisOptions
from mesh.analysis.preference import majority_summary, participant_majorities, preference_tests
from mesh.analysis.synthetic import STUDY_AGENTS, STUDY_LAYOUTS
from mesh.analysis.tables import LIKERT_ITEMS, validate_tables


@dataclass
class Results:
    """Everything the report shows; tables are DataFrames keyed by measure."""

    n_participants: int
    exclusions: Exclusions
    layouts: list[str]
    agents: list[str]
    measures: list[str]
    cells: dict[str, pd.DataFrame] = field(default_factory=dict)
    n_dropped: dict[str, int] = field(default_factory=dict)
    anova: dict[str, pd.DataFrame] = field(default_factory=dict)
    posthoc: dict[str, pd.DataFrame] = field(default_factory=dict)
    preference: pd.DataFrame | None = None
    majorities: pd.DataFrame | None = None
    majority: dict | None = None
    cronbach_alpha: float | None = None
    options: AnalysisOptions = field(default_factory=AnalysisOptions)
    n_simulated: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    balance: dict | None = None

    @property
    def alpha(self) -> float:
        return self.options.alpha


def _ordered(values: pd.Series, known: tuple[str, ...]) -> list[str]:
    """Levels in the paper's order first (``known``), then any others sorted."""
    present = set(values)
    return [v for v in known if v in present] + sorted(present - set(known))


def _check_population(participants: pd.DataFrame, exc: Exclusions) -> None:
    n_completed = int(participants["completed"].sum())
    if n_completed == 0:
        raise AnalysisError("The study has no completed participants, so there is nothing to analyse.")
    if not exc.included:
        raise AnalysisError(
            f"No participant is left after the exclusions "
            f"({', '.join(f'{k}: {v}' for k, v in exc.counts.items())}), so there is nothing to analyse."
        )


def resolve_options(options: AnalysisOptions | None = None, **overrides) -> AnalysisOptions:
    """``options`` (default: the paper's) with fields replaced by ``overrides`` (e.g. ``alpha=0.01``);
    an unknown name raises :class:`AnalysisError`."""
    base = options or AnalysisOptions()
    unknown = sorted(set(overrides) - set(base.as_dict()))
    if unknown:
        raise AnalysisError(f"Unknown analysis option(s) {unknown}; known are {sorted(base.as_dict())}.")
    return replace(base, **overrides) if overrides else base


def run_analysis(
    tables: dict[str, pd.DataFrame],
    *,
    measures: tuple[str, ...] = DEFAULT_MEASURES,
    options: AnalysisOptions | None = None,
    **overrides,
) -> Results:
    """Validate the tidy tables and run every test with ``options`` (see :func:`resolve_options`
    for ``overrides``); raises :class:`AnalysisError` on unusable input."""
    opts = resolve_options(options, **overrides)
    unknown = [m for m in measures if m not in MEASURES]
    if unknown:
        raise AnalysisError(f"Unknown measure(s) {unknown}; known measures are {list(MEASURES)}.")
    t = validate_tables(tables)
    exc = apply_exclusions(
        t["participants"],
        t["rounds"],
        min_key_presses=opts.min_key_presses,
        outlier_sd=opts.outlier_sd,
        key_press_stat=opts.key_press_stat,
        include_out_of_design=opts.include_out_of_design,
    )
    _check_population(t["participants"], exc)
    rounds, res_notes = _clean_likert(t["rounds"][t["rounds"]["participant"].isin(exc.included)])
    rounds = add_subjective(rounds)
    layouts = _ordered(rounds["layout"], STUDY_LAYOUTS)
    agents = _ordered(rounds["agent"], STUDY_AGENTS)
    if len(layouts) < 2 or len(agents) < 2:
        raise AnalysisError(
            f"The layout x agent ANOVA needs at least 2 layouts and 2 agents; the rounds have "
            f"{len(layouts)} layout(s) and {len(agents)} agent(s)."
        )
    res = Results(
        len(t["participants"]),
        exc,
        layouts,
        agents,
        list(measures),
        options=opts,
        n_simulated=int(t["participants"]["simulated"].sum()),
        counts=_counts(t),
        notes=exc.notes + res_notes,
    )
    res.balance = design_balance(t["rounds"], exc.included, layouts, agents)
    for m in measures:
        cd = cell_data(rounds, m, layouts, agents)
        res.cells[m], res.n_dropped[m] = cd.long, cd.n_dropped
        if cd.note:
            res.notes.append(cd.note)
        res.anova[m] = rm_anova2(cd.long, m, opts.alpha, gg=opts.gg, mauchly=opts.mauchly)
        interaction_p = res.anova[m]["p"].iloc[2]
        res.posthoc[m] = posthoc_cells(cd.cells, layouts, agents, opts.ci_level).assign(
            interaction_significant=bool(interaction_p < opts.alpha)
        )
    res.cronbach_alpha = cronbach_alpha(rounds)
    _add_preference(res, t["preferences"][t["preferences"]["participant"].isin(exc.included)])
    return res


def _counts(t: dict[str, pd.DataFrame]) -> dict[str, int]:
    """What the analysis read (before exclusions), for the provenance block."""
    p = t["participants"]
    return {
        "participants": len(p),
        "completed": int(p["completed"].sum()),
        "simulated": int(p["simulated"].sum()),
        "rounds": len(t["rounds"]),
        "preference_answers": len(t["preferences"]),
    }


def _clean_likert(rounds: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """Treat Likert answers outside 1..5 as missing; returns the rounds and a note if any were."""
    items = rounds[list(LIKERT_ITEMS)]
    bad = items.notna() & ~items.isin([1, 2, 3, 4, 5])
    n_bad = int(bad.to_numpy().sum())
    if not n_bad:
        return rounds, []
    rounds = rounds.copy()
    rounds[list(LIKERT_ITEMS)] = items.mask(bad)
    return rounds, [f"{n_bad} Likert answer(s) outside 1..5 were treated as missing."]


def _add_preference(res: Results, prefs: pd.DataFrame) -> None:
    """Run the preference tests on the included participants' answers, noting what was ignored."""
    agents = res.agents
    dup = prefs.duplicated(["participant", "layout"], keep="last")
    if dup.any():
        res.notes.append(
            f"{int(dup.sum())} repeated preference answer(s) were replaced by the participant's last one."
        )
        prefs = prefs[~dup]
    bad = ~prefs["choice"].isin(agents)
    if bad.any():
        res.notes.append(f"{int(bad.sum())} preference answer(s) naming no agent of the study were ignored.")
    if len(prefs) == 0:
        res.notes.append("No preference answers from included participants: no preference test.")
    else:
        res.preference = preference_tests(prefs, res.layouts, agents)
        res.majorities = participant_majorities(prefs, agents)
        res.majority = majority_summary(res.majorities, agents)
