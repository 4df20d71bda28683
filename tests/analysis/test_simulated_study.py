"""A study simulated through the real server (`mesh study simulate`, 12 participants), analysed with
`mesh study analyze --json`, and its ANOVA recomputed independently with statsmodels' AnovaRM."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from statsmodels.stats.anova import AnovaRM

from mesh.analysis.measures import add_subjective
from mesh.provenance import file_digest
from mesh.study.export import load_tidy

N = 12


def _mesh(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mesh", *args], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("simulated")
    cfg = tmp / "study.toml"
    cfg.write_text(
        'layouts = ["cramped_room", "asymmetric_advantages", "coordination_ring"]\n'
        'round_s = 9.0\nagents = ["greedy", "random"]\n'
    )
    db = f"sqlite:///{tmp}/sim.db"
    r = _mesh("study", "simulate", "--participants", str(N), "--db", db, "--config", str(cfg), "--seed", "1")
    assert r.returncode == 0, r.stdout + r.stderr[-2000:]
    a = _mesh("study", "analyze", "--db", db, "--out", str(tmp / "report"), "--json", "--config", str(cfg))
    assert a.returncode == 0, a.stderr[-2000:]
    return db, tmp / "report", json.loads(a.stdout), cfg


def test_report_is_marked_simulated_with_its_provenance_first(simulated):
    db, out, result, cfg = simulated
    prov = result["provenance"]
    assert prov["digests"]["study_config"] == file_digest(cfg)
    assert prov["simulated"] is True and prov["n_simulated"] == N
    assert prov["source"] == {"kind": "database", "location": db}
    assert prov["counts"]["participants"] == N and prov["counts"]["rounds"] == N * 6
    text = (out / "report.md").read_text()
    first_section = next(line for line in text.splitlines() if line.startswith("## "))
    assert first_section == "## Provenance"
    assert f"**Simulated data: {N} of {N} participants are simulated" in text


def test_three_eta_squared_and_per_participant_preference(simulated):
    _, _, result, _ = simulated
    for rows in result["anova"].values():
        for row in rows:
            assert {"n2", "np2", "ng2"} <= set(row)
    finite = [r for rows in result["anova"].values() for r in rows if r["np2"] is not None]
    assert finite and all(r["n2"] <= r["ng2"] <= r["np2"] for r in finite)
    by_person = result["preference_by_participant"]
    assert by_person["n_participants"] == N
    assert sum(by_person["counts"].values()) + by_person["tied"] == N
    for row in result["preference"].values():
        assert row["df"] == 1 and row["n"] == N and row["p_binom"] is not None


def test_anova_matches_statsmodels_anovarm_on_the_simulated_study(simulated):
    db, _, result, _ = simulated
    rounds = add_subjective(load_tidy(db)["rounds"])
    checked = 0
    for measure, rows in result["anova"].items():
        if any(r["F"] is None for r in rows):
            continue  # a measure without error variance has no F in either implementation
        cells = rounds.groupby(["participant", "layout", "agent"], as_index=False)[measure].mean()
        ref = AnovaRM(cells, measure, "participant", within=["layout", "agent"]).fit().anova_table
        ref = ref.loc[["layout", "agent", "layout:agent"]]
        np.testing.assert_allclose([r["F"] for r in rows], ref["F Value"], rtol=1e-9)
        np.testing.assert_allclose([r["ddof1"] for r in rows], ref["Num DF"])
        np.testing.assert_allclose([r["ddof2"] for r in rows], ref["Den DF"])
        np.testing.assert_allclose([r["p_unc"] for r in rows], ref["Pr > F"], rtol=1e-7, atol=1e-14)
        # partial eta squared is F·df1 / (F·df1 + df2) of statsmodels' table
        np2 = ref["F Value"] * ref["Num DF"] / (ref["F Value"] * ref["Num DF"] + ref["Den DF"])
        np.testing.assert_allclose([r["np2"] for r in rows], np2, rtol=1e-9)
        checked += 1
    assert checked >= 4, f"only {checked} measures had an F to compare"
