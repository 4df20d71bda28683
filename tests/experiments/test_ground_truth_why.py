"""The 'why' measurements of the ground-truth pool on hand-made game tables."""

from __future__ import annotations

import numpy as np
import pandas as pd

from mesh.data.subtasks import SUBTASKS
from mesh.experiments.ground_truth import why


def _games(rng, gap: float) -> pd.DataFrame:
    """Two classes of 3 partners, 8 games each in one seat; class 1 fetches ``gap`` more dishes."""
    rows = []
    for label in (0, 1):
        for p in range(3):
            for g in range(8):
                own = {f"own:{s}": int(rng.poisson(10)) for s in SUBTASKS}
                own["own:pickup_dish"] = int(rng.poisson(5 + gap * label))
                rows.append({"team": f"{label}{p}{g}", "seat": 0, "member": f"c{label}p{p}", "label": label,
                             "soups": 5, **own, **{f"mate:{s}": int(rng.poisson(10)) for s in SUBTASKS}})
    return pd.DataFrame(rows)


def test_separability_sees_a_class_difference_and_not_a_missing_one():
    rng = np.random.default_rng(0)
    apart = why.separability(_games(rng, 20.0))["cv_accuracy"]["partner chef 2"]
    same = why.separability(_games(rng, 0.0))["cv_accuracy"]["partner chef 2"]
    assert apart["own"]["leave_one_partner_out"] >= 0.9
    assert same["own"]["leave_one_partner_out"] <= 0.75
    assert apart["teammate"]["leave_one_partner_out"] <= 0.75  # the teammate's counts carry no label here
