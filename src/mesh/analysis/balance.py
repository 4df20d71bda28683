"""The counterbalancing of the participants an analysis analyses: every cell family's counts over
their played rounds (the families of :mod:`mesh.study.design`), and whether each is balanced."""

from __future__ import annotations

import pandas as pd

from mesh.study.design import cell_counts, is_balanced

#: The round columns the balance needs (the study export has them; hand-made tables may not).
BALANCE_COLUMNS = ("label", "layout_position", "agent_index", "round_index")


def design_balance(rounds: pd.DataFrame, participants: list[str], layouts: list[str],
                   agents: list[str]) -> dict | None:
    """``{"participants", "balanced": {family: bool}, "all_balanced", "counts"}`` over the rounds of
    ``participants``; None when the rounds lack the design's columns."""
    if not set(BALANCE_COLUMNS) <= set(rounds.columns):
        return None
    r = rounds[rounds["participant"].isin(participants)].sort_values(["participant", "round_index"])
    labels = sorted(r["label"].astype(str).unique())
    positions = sorted(int(v) for v in r["agent_index"].unique())
    played = [[{"layout": x.layout, "agent": x.agent, "label": str(x.label), "round_index": int(x.round_index),
                "layout_position": int(x.layout_position), "agent_index": int(x.agent_index)}
               for x in g.itertuples()] for _, g in r.groupby("participant", sort=True)]
    counts = cell_counts(layouts, agents, labels, positions, played)
    balanced = is_balanced(counts)
    return {"participants": len(played), "balanced": balanced, "all_balanced": all(balanced.values()),
            "counts": counts}


def balance_sentence(balance: dict | None) -> str:
    """One sentence for report.md."""
    if balance is None:
        return "Design balance: not reported (the rounds table lacks the design's columns)."
    n = balance["participants"]
    if balance["all_balanced"]:
        return f"Design balance over the {n} analysed participants: every counterbalanced cell family is balanced."
    off = [f for f, ok in balance["balanced"].items() if not ok]
    return (f"Design balance over the {n} analysed participants: unbalanced in {', '.join(off)} "
            f"(cell counts in result.json's balance).")
