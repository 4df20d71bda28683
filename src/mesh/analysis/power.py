"""Power (and type-I error) by simulation: many synthetic studies, the share with significant tests."""

from __future__ import annotations

import numpy as np

from mesh.analysis.anova import posthoc_cells, rm_anova2_cells
from mesh.analysis.measures import add_subjective, cell_data
from mesh.analysis.synthetic import STUDY_AGENTS, STUDY_LAYOUTS, make_study


def simulate_power(
    n_participants: int,
    effects: dict | None = None,
    *,
    measure: str = "soups",
    n_sims: int = 200,
    alpha: float = 0.05,
    seed: int = 0,
    **study_kwargs,
) -> dict:
    """Simulate ``n_sims`` studies with :func:`make_study` and return the rejection rates at ``alpha``.

    Each study runs the same ANOVA (numpy engine, sphericity/GG as in the report) and post-hocs as
    :func:`mesh.analysis.report.analyze` on ``measure``. Returns ``{"n_sims", "n_participants",
    "measure", "alpha", "anova": {source: rate}, "anova_uncorrected": {source: rate},
    "posthoc": {layout: rate}, "posthoc_any": rate}``; ``anova`` counts the reported ``p``
    (GG-corrected where sphericity fails), ``anova_uncorrected`` the uncorrected ``p_unc``.
    """
    layouts = list(study_kwargs.get("layouts", STUDY_LAYOUTS))
    agents = list(study_kwargs.get("agents", STUDY_AGENTS))
    seeds = np.random.default_rng(seed).integers(0, 2**32 - 1, size=n_sims)
    anova_hits: dict[str, int] = {}
    unc_hits: dict[str, int] = {}
    post_hits = dict.fromkeys(layouts, 0)
    any_hits = 0
    for s in seeds:
        study = make_study(n_participants, effects, int(s), **study_kwargs)
        rounds = add_subjective(study["rounds"])
        cd = cell_data(rounds, measure, layouts, agents)
        aov = rm_anova2_cells(cd.cells, alpha)
        for source, p, p_unc in zip(aov["Source"], aov["p"], aov["p_unc"], strict=True):
            anova_hits[source] = anova_hits.get(source, 0) + int(p < alpha)
            unc_hits[source] = unc_hits.get(source, 0) + int(p_unc < alpha)
        post = posthoc_cells(cd.cells, layouts, agents)
        sig = post["p_corr"] < alpha
        for layout in post.loc[sig, "layout"]:
            post_hits[layout] += 1
        any_hits += int(sig.any())
    return {
        "n_sims": n_sims,
        "n_participants": n_participants,
        "measure": measure,
        "alpha": alpha,
        "anova": {k: v / n_sims for k, v in anova_hits.items()},
        "anova_uncorrected": {k: v / n_sims for k, v in unc_hits.items()},
        "posthoc": {k: v / n_sims for k, v in post_hits.items()},
        "posthoc_any": any_hits / n_sims,
    }
