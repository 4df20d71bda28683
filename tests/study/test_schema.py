"""Study databases from another schema version are refused with one sentence."""

from __future__ import annotations

import sqlite3
import subprocess
import sys

import pytest

from mesh.study.errors import StudyDBError
from mesh.study.export import load_tidy
from mesh.study.schema import SCHEMA_VERSION, open_engine


def test_new_database_gets_the_current_version(tmp_path):
    url = f"sqlite:///{tmp_path / 'new.db'}"
    open_engine(url).dispose()
    con = sqlite3.connect(tmp_path / "new.db")
    assert con.execute("select value from schema_info where key='schema_version'").fetchone() == (str(SCHEMA_VERSION),)
    tables = load_tidy(url)
    assert set(tables) == {"participants", "rounds", "preferences"} and len(tables["rounds"]) == 0


def test_older_and_newer_schemas_are_refused(tmp_path):
    old = tmp_path / "old.db"
    con = sqlite3.connect(old)
    con.execute("create table participants (id integer primary key, pid text)")
    con.commit()
    with pytest.raises(StudyDBError, match="no schema version"):
        load_tidy(f"sqlite:///{old}")
    newer = tmp_path / "newer.db"
    open_engine(f"sqlite:///{newer}").dispose()
    con = sqlite3.connect(newer)
    con.execute("update schema_info set value='99' where key='schema_version'")
    con.commit()
    with pytest.raises(StudyDBError, match="schema version 99"):
        load_tidy(f"sqlite:///{newer}")
    out = subprocess.run([sys.executable, "-m", "mesh", "study", "analyze", "--db", f"sqlite:///{old}", "--out",
                          str(tmp_path / "rep"), "--json"], capture_output=True, text=True)
    assert out.returncode == 1 and "Traceback" not in out.stderr and "schema version" in out.stderr


def test_no_completed_participants_is_one_sentence(tmp_path):
    url = f"sqlite:///{tmp_path / 'empty.db'}"
    open_engine(url).dispose()
    out = subprocess.run([sys.executable, "-m", "mesh", "study", "analyze", "--db", url, "--out",
                          str(tmp_path / "rep"), "--json"], capture_output=True, text=True)
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_a_database_from_before_human_human_studies_gets_their_columns(tmp_path):
    """A study database written before the human-human columns existed opens, gains them, and exports."""
    import sqlalchemy as sa

    path = tmp_path / "before.db"
    open_engine(f"sqlite:///{path}").dispose()
    con = sqlite3.connect(path)
    for table, col in (("participants", "ended"), ("rounds", "partner_id"), ("rounds", "pair_round_id"),
                       ("server_runs", "layouts")):
        con.execute(f"alter table {table} drop column {col}")
    con.commit()
    con.close()
    eng = open_engine(f"sqlite:///{path}")
    cols = {t: {c["name"] for c in sa.inspect(eng).get_columns(t)} for t in ("participants", "rounds", "server_runs")}
    eng.dispose()
    assert "ended" in cols["participants"] and {"partner_id", "pair_round_id"} <= cols["rounds"]
    assert "layouts" in cols["server_runs"]
    assert set(load_tidy(f"sqlite:///{path}")) == {"participants", "rounds", "preferences"}
