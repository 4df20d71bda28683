"""analyze() reports the counterbalancing of the participants it analyses, and by default analyses
the in-design finishers only (the slot owners): a drop-out run's returners, who finished after
their slot was refilled, are listed and left out unless asked for."""

from __future__ import annotations

import numpy as np
import pandas as pd

from mesh.analysis.report import analyze
from mesh.study.config import load_config
from mesh.study.design import block_size, plan_for, rounds_of


def _drop_out_run(n_owners: int, returners: list[int], seed: int = 0) -> dict[str, pd.DataFrame]:
    """Tidy tables of a run: ``n_owners`` finishers in slots 0..n-1 and, for each slot in
    ``returners``, one more finisher of that slot whose slot was released while they were away."""
    cfg = load_config(None, layouts=["cramped_room", "forced_coordination"], agents=["greedy", "random"])
    rng = np.random.default_rng(seed)
    parts, rows, prefs = [], [], []
    for k, slot in enumerate([*range(n_owners), *returners]):
        pid = f"p{k:03d}"
        parts.append({"participant": pid, "completed": True, "condition_order": "x", "slot": slot,
                      "slot_released": k >= n_owners, "simulated": True})
        for r in rounds_of(plan_for(cfg, slot)):
            soups = int(rng.integers(2, 9)) + (2 if r["agent"] == "greedy" else 0)
            q = rng.integers(1, 6, size=4)
            rows.append({"participant": pid, **r, "soups": soups, "key_presses": int(60 + rng.integers(0, 20)),
                         "human_idle_s": float(rng.uniform(5, 20)), "robot_idle_s": float(rng.uniform(5, 20)),
                         "concurrent_s": float(rng.uniform(5, 20)), "functional_delay_s": float(rng.uniform(0, 5)),
                         "q1": q[0], "q2": q[1], "q3": q[2], "q4": q[3]})
        for layout in cfg.layouts:
            prefs.append({"participant": pid, "layout": layout, "choice": str(rng.choice(cfg.agents))})
    assert block_size(cfg) == 8
    return {"participants": pd.DataFrame(parts), "rounds": pd.DataFrame(rows), "preferences": pd.DataFrame(prefs)}


def test_the_in_design_finishers_are_analysed_and_their_balance_reported(tmp_path):
    tables = _drop_out_run(16, returners=[0, 3, 5])
    res = analyze(tables, tmp_path / "a", figures=False)
    assert res["n_included"] == 16 and res["exclusions"]["out_of_design"] == 3
    assert res["out_of_design"] == ["p016", "p017", "p018"]
    bal = res["balance"]
    assert bal["participants"] == 16 and bal["all_balanced"] and all(bal["balanced"].values())
    assert set(bal["counts"]["first_in_layout"].values()) == {8}  # 16 participants x 2 layouts / 4 cells
    report = (tmp_path / "a" / "report.md").read_text()
    assert "Design balance over the 16 analysed participants: every counterbalanced cell family is balanced." in report
    excl = pd.read_csv(tmp_path / "a" / "exclusions.csv")
    assert (excl["excluded_by"] == "out_of_design").sum() == 3  # listed

    # Asked for, the returners are analysed too, and the balance says that it no longer holds.
    res = analyze(tables, tmp_path / "b", figures=False, include_out_of_design=True)
    assert res["n_included"] == 19 and res["exclusions"]["out_of_design"] == 0 and res["out_of_design"] == []
    assert res["balance"]["participants"] == 19 and not res["balance"]["all_balanced"]
    assert "unbalanced in" in (tmp_path / "b" / "report.md").read_text()
    assert res["options"]["include_out_of_design"] is True
