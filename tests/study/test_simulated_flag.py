"""participants.simulated: False for people, set by `mesh study simulate`, added to older databases."""

from __future__ import annotations

import sqlite3

from mesh.study.config import load_config
from mesh.study.db import Store
from mesh.study.design import condition_for, condition_order, plan_for
from mesh.study.export import load_tidy
from mesh.study.schema import open_engine
from mesh.study.simulate import mark_simulated


def _add_participant(url: str, pid: str) -> None:
    cfg = load_config()
    st = Store(url)
    try:
        st.create_participant(pid, f"token-{pid}", lambda n: plan_for(cfg, n), condition_order, lambda: "CODE",
                              lambda n: condition_for(cfg, n))
    finally:
        st.close()


def test_people_are_not_simulated_and_mark_simulated_flags_only_the_given_ids(tmp_path):
    url = f"sqlite:///{tmp_path / 'study.db'}"
    for pid in ("person", "sim-0-0000", "sim-0-0001"):
        _add_participant(url, pid)
    assert not load_tidy(url)["participants"]["simulated"].any()
    assert mark_simulated(url, ["sim-0-0000", "sim-0-0001", "sim-0-0002"]) == 2
    flags = load_tidy(url)["participants"].set_index("participant")["simulated"].to_dict()
    assert flags == {"person": False, "sim-0-0000": True, "sim-0-0001": True}


def test_a_database_written_before_the_column_gets_it_on_open(tmp_path):
    path = tmp_path / "old.db"
    url = f"sqlite:///{path}"
    _add_participant(url, "earlier-person")
    con = sqlite3.connect(path)
    con.execute("alter table participants drop column simulated")  # the layout before the column
    con.commit()
    assert "simulated" not in [r[1] for r in con.execute("pragma table_info(participants)")]
    con.close()
    tidy = load_tidy(url)  # opens (and migrates) instead of refusing the database
    assert tidy["participants"]["participant"].tolist() == ["earlier-person"]
    assert tidy["participants"]["simulated"].tolist() == [False]
    open_engine(url).dispose()  # a second open finds the column and changes nothing
    con = sqlite3.connect(path)
    assert [r[1] for r in con.execute("pragma table_info(participants)")].count("simulated") == 1
