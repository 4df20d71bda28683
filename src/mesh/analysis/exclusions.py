"""Participant exclusions, as in the paper (§VII): incomplete, too few key presses, key-press outliers.

Rules are applied in this order, and each participant is counted under the first rule that excludes
them:

1. ``incomplete``: ``completed`` is false, or the participant has no recorded main rounds.
2. ``low_key_presses``: fewer than ``min_key_presses`` (10) key presses in any round.
2b. ``out_of_design``: a completed participant who does not own a counterbalancing slot
   (``slot_released``: they were away past the slot time-out and a newcomer took their slot), unless
   ``include_out_of_design``. The in-design finishers fill whole blocks; the others are listed.
3. ``key_press_outlier``: the square root of the participant's *mean* key presses per round
   (``key_press_stat="mean"``, the default) or *total* key presses (``"total"``) lies more than
   ``outlier_sd`` (3) sample standard deviations from the mean over the participants left after
   rules 1-2b. The mean keeps participants with a missing round comparable; the paper does not say
   which it used.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

RULES: tuple[str, ...] = ("incomplete", "low_key_presses", "out_of_design", "key_press_outlier")


@dataclass
class Exclusions:
    """Who is analysed: ``included`` participant ids, ``counts`` by rule and a per-participant table."""

    included: list[str]
    counts: dict[str, int]
    table: pd.DataFrame
    notes: list[str] = field(default_factory=list)


def sqrt_key_press_z(rounds: pd.DataFrame, participants: list[str], stat: str = "mean") -> pd.Series:
    """z-score of sqrt(mean key presses per round), or of sqrt(total key presses) with
    ``stat="total"``, of each listed participant (NaN if undefined)."""
    if stat not in ("mean", "total"):
        raise ValueError(f"stat must be 'mean' or 'total', not {stat!r}")
    grouped = rounds[rounds["participant"].isin(participants)].groupby("participant")["key_presses"]
    value = grouped.mean() if stat == "mean" else grouped.sum()
    root = np.sqrt(value.clip(lower=0))
    sd = root.std(ddof=1)
    if len(root) < 2 or not np.isfinite(sd) or sd == 0:
        return pd.Series(0.0, index=root.index)
    return (root - root.mean()) / sd


def apply_exclusions(
    participants: pd.DataFrame,
    rounds: pd.DataFrame,
    *,
    min_key_presses: int = 10,
    outlier_sd: float = 3.0,
    key_press_stat: str = "mean",
    include_out_of_design: bool = False,
) -> Exclusions:
    """Apply the rules in order and return who is left, with counts by rule.

    ``participants.slot_released`` (optional; absent: everyone owns their slot) marks who does not
    own a slot; with ``include_out_of_design`` they are analysed like the others."""
    ids = participants["participant"].tolist()
    with_rounds = set(rounds["participant"])
    reason: dict[str, str | None] = dict.fromkeys(ids)
    completed = dict(zip(participants["participant"], participants["completed"], strict=True))
    for pid in ids:
        if not completed[pid] or pid not in with_rounds:
            reason[pid] = "incomplete"

    min_kp = rounds.groupby("participant")["key_presses"].min()
    mean_kp = rounds.groupby("participant")["key_presses"].mean()
    total_kp = rounds.groupby("participant")["key_presses"].sum()
    for pid in ids:
        if reason[pid] is None and min_kp.get(pid, np.nan) < min_key_presses:
            reason[pid] = "low_key_presses"

    if "slot_released" in participants and not include_out_of_design:
        released = dict(zip(participants["participant"], participants["slot_released"].fillna(False).astype(bool),
                            strict=True))
        for pid in ids:
            if reason[pid] is None and released[pid]:
                reason[pid] = "out_of_design"

    left = [pid for pid in ids if reason[pid] is None]
    z = sqrt_key_press_z(rounds, left, key_press_stat)
    for pid in left:
        if abs(z.get(pid, 0.0)) > outlier_sd:
            reason[pid] = "key_press_outlier"

    counts = {rule: sum(1 for r in reason.values() if r == rule) for rule in RULES}
    table = pd.DataFrame(
        {
            "participant": ids,
            "excluded_by": [reason[p] for p in ids],
            "mean_key_presses": [mean_kp.get(p, np.nan) for p in ids],
            "total_key_presses": [total_kp.get(p, np.nan) for p in ids],
            "min_key_presses": [min_kp.get(p, np.nan) for p in ids],
            "sqrt_key_press_z": [z.get(p, np.nan) for p in ids],
        }
    )
    notes = []
    unknown = sorted(with_rounds - set(ids))
    if unknown:
        notes.append(
            f"{len(unknown)} participant(s) with rounds but absent from the participants table were ignored."
        )
    return Exclusions([p for p in ids if reason[p] is None], counts, table, notes)
