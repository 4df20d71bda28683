"""The paired table from two saved `mesh evaluate --json` outputs."""

from __future__ import annotations

import pytest

from mesh.errors import MeshError
from mesh.evaluate.paired import paired_rows


def rows(agent, means, games=20, seeds=(0, 1, 2)):
    return [{"layout": "cramped_room", "agent_index": 0, "agent": agent, "games_per_partner": games,
             "train_seeds": list(seeds),
             "per_partner": [{"member": f"t-{i}:0", "soups_mean": m} for i, m in enumerate(means)]}]


def test_members_are_paired_by_name_and_the_verdict_follows_the_interval():
    a = rows("new", [10.0, 9.0, 8.0, 7.5])
    b = rows("baseline", [9.0, 8.2, 7.1, 6.4])[0]
    b["per_partner"] = b["per_partner"][::-1]  # order does not matter, names do
    (r,) = paired_rows(a, [b])
    assert r["diff"] == pytest.approx((1.0 + 0.8 + 0.9 + 1.1) / 4)
    assert r["ci_low"] > 0 and r["verdict"] == "wins" and r["members_better"] == 4
    (tie,) = paired_rows(rows("new", [9.0, 8.0, 7.0]), rows("baseline", [9.5, 7.5, 7.0]))
    assert tie["verdict"] == "ties"


def test_files_of_different_games_are_refused():
    with pytest.raises(MeshError, match="same games"):
        paired_rows(rows("new", [1.0, 2.0]), rows("baseline", [1.0, 2.0], seeds=(0,)))
