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


def test_holm_is_over_the_files_cells_and_seeds_are_differenced():
    def cells(agent, means_per_cell, seed_means):
        out = []
        for idx, means in enumerate(means_per_cell):
            out += [{"layout": "cramped_room", "agent_index": idx, "agent": agent, "games_per_partner": 20,
                     "train_seeds": [0, 1], "seed_soups_means": seed_means,
                     "per_partner": [{"member": f"t-{i}:0", "soups_mean": m} for i, m in enumerate(means)]}]
        return out

    a = cells("new", [[10.0, 9.1, 8.0, 7.3, 6.2], [9.0, 9.5, 7.0, 7.4, 6.0]], [8.0, 9.0])
    b = cells("old", [[9.0, 8.2, 7.1, 6.4, 5.1], [8.9, 9.0, 7.2, 6.9, 5.9]], [7.5, 8.0])
    first, second = paired_rows(a, b)
    assert first["verdict"] == "wins" and first["p_holm"] == pytest.approx(min(1.0, 2 * first["p"]))
    assert second["p_holm"] >= second["p"] and second["verdict_holm"] == "ties"
    assert first["seed_diffs"] == [0.5, 1.0]
