"""The provenance block: credentials stripped, counts and digests, bold when simulated, first in report.md."""

from __future__ import annotations

import json
import sys
import types
from datetime import UTC, datetime

from mesh.analysis.report import analyze, analyze_db
from mesh.analysis.synthetic import make_study
from mesh.provenance import (
    build_provenance,
    database_source,
    digest,
    provenance_markdown,
    redact_url,
    trial_store_source,
)


def test_database_urls_lose_their_credentials():
    assert redact_url("postgresql://ann:s3cret@db.lab:5432/study?sslmode=require&password=x") == (
        "postgresql://db.lab:5432/study?sslmode=require"
    )
    assert redact_url("postgresql+psycopg://ann@db.lab/study") == "postgresql+psycopg://db.lab/study"
    assert redact_url("sqlite:////tmp/study.db") == "sqlite:////tmp/study.db"
    assert "s3cret" not in redact_url("not a url ann:s3cret@host")


def test_provenance_fields_and_markdown():
    when = datetime(2026, 5, 1, 12, 0, 30, 123, tzinfo=UTC)
    p = build_provenance(
        trial_store_source("data/trials.npz"),
        {"trials": 80},
        digests={"strategies": digest({"k": 3}), "library": "sha256:0123456789abcdef"},
        created=when,
    )
    assert p["created_utc"] == "2026-05-01T12:00:30Z" and p["simulated"] is False and p["n_simulated"] == 0
    assert p["source"] == {"kind": "trial store", "location": "data/trials.npz"}
    assert p["digests"]["strategies"] == digest({"k": 3}) != digest({"k": 4})
    assert p["mesh_version"] and "git_commit" in p
    md = provenance_markdown(p)
    assert md.startswith("## Provenance") and "trial store `data/trials.npz`" in md
    assert "**" not in md and "strategies `sha256:" in md
    sim = build_provenance(database_source("sqlite:///x.db"), {"participants": 12}, n_simulated=12)
    assert sim["simulated"] is True
    assert "**Simulated data: 12 of 12 participants are simulated" in provenance_markdown(sim)
    forced = build_provenance(trial_store_source("t.npz"), {"games": 5}, simulated=True)
    assert "**Simulated data: the data are simulated" in provenance_markdown(forced)


def test_study_report_starts_with_provenance_and_marks_simulated_participants(tmp_path):
    tables = make_study(12, {"soups": 1.0}, seed=4)
    tables["participants"]["simulated"] = [i < 3 for i in range(len(tables["participants"]))]
    res = analyze(tables, tmp_path, figures=False)
    text = (tmp_path / "report.md").read_text()
    sections = [line for line in text.splitlines() if line.startswith("## ")]
    assert sections[0] == "## Provenance" and sections[1] == "## Options in force"
    assert text.index("**Simulated data: 3 of 12 participants are simulated") < text.index("## Options")
    prov = json.loads((tmp_path / "result.json").read_text())["provenance"]
    assert prov == res["provenance"] and list(res)[0] == "provenance"
    assert prov["simulated"] is True and prov["n_simulated"] == 3 and prov["counts"]["participants"] == 12
    assert set(prov["digests"]) == {"data", "design", "analysis_options"}


def test_real_people_are_not_marked_and_the_data_digest_follows_the_data(tmp_path):
    tables = make_study(10, {"soups": 1.0}, seed=4)
    tables["participants"] = tables["participants"].drop(columns="simulated")
    a = analyze(tables, tmp_path / "a", figures=False)
    assert a["provenance"]["simulated"] is False
    assert "Simulated data" not in (tmp_path / "a" / "report.md").read_text()
    tables["rounds"].loc[0, "soups"] += 1
    b = analyze(tables, tmp_path / "b", figures=False)
    assert a["provenance"]["digests"]["data"] != b["provenance"]["digests"]["data"]
    assert a["provenance"]["digests"]["design"] == b["provenance"]["digests"]["design"]
    c = analyze(tables, tmp_path / "c", figures=False, gg="always")
    assert c["provenance"]["digests"]["analysis_options"] != b["provenance"]["digests"]["analysis_options"]


def test_analyze_db_names_the_database_without_credentials(tmp_path, monkeypatch):
    export = types.ModuleType("mesh.study.export")
    export.load_tidy = lambda url: make_study(8, {"soups": 1.0}, seed=2)
    monkeypatch.setitem(sys.modules, "mesh.study.export", export)
    monkeypatch.setattr("mesh.analysis.report.load_tidy", export.load_tidy)
    r = analyze_db("postgresql://ann:s3cret@db.lab/study", tmp_path, figures=False)
    assert r["provenance"]["source"] == {"kind": "database", "location": "postgresql://db.lab/study"}
    assert "s3cret" not in (tmp_path / "report.md").read_text() + (tmp_path / "result.json").read_text()
