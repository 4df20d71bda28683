"""Simulated participants do not depend on the machine's speed: a lockstep simulation with the
same seed gives the same tidy tables, steps and trial ids when the bots are slowed down at random
(as on a loaded machine), for human-agent and human-human studies. Simulations never fill a
study's database, and default databases live in the cache."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import sqlalchemy as sa

from mesh.study.config import load_config
from mesh.study.db import Store
from mesh.study.design import condition_for, condition_order, plan_for
from mesh.study.errors import StudyDBError
from mesh.study.export import load_pair_rounds, load_tidy
from mesh.study.locations import default_study_db, new_simulation_db
from mesh.study.schema import open_engine, steps
from mesh.study.simulate import simulate

AGENT_STUDY = 'layouts = ["cramped_room"]\nround_s = 6.0\nagents = ["greedy", "random"]\n'


def _steps(db: str) -> pd.DataFrame:
    eng = open_engine(db)
    with eng.connect() as c:
        df = pd.DataFrame(c.execute(sa.select(steps)).mappings().all())
    eng.dispose()
    return df.drop(columns="id").sort_values(["round_id", "t"]).reset_index(drop=True)


@pytest.mark.parametrize("mode", ["human-agent", "human-human"])
def test_same_seed_same_data_however_slow_the_bots(tmp_path, mode):
    cfg = tmp_path / "study.toml"
    cfg.write_text(AGENT_STUDY)
    dbs = [f"sqlite:///{tmp_path}/{name}.db" for name in ("quick", "slowed")]
    runs = [simulate(4, db, config=str(cfg), seed=5, mode=mode, jitter_s=jitter)
            for db, jitter in zip(dbs, (0.0, 0.004), strict=True)]
    assert all(r["completed"] == 4 for r in runs), runs
    quick, slowed = (load_tidy(db) for db in dbs)
    for name in ("participants", "rounds", "preferences"):
        pd.testing.assert_frame_equal(quick[name], slowed[name])
    pd.testing.assert_frame_equal(load_pair_rounds(dbs[0]), load_pair_rounds(dbs[1]))
    a, b = _steps(dbs[0]), _steps(dbs[1])
    assert len(a) > 0 and (a["lateness_ms"] == 0).all()  # no step waited for a clock
    pd.testing.assert_frame_equal(a, b)  # the same actions, states, key logs and (simulated) times
    if mode == "human-human":
        assert len(load_pair_rounds(dbs[0])) == 4
    else:
        assert len(quick["rounds"]) == 8


def test_simulate_never_fills_a_study_database(tmp_path):
    cfg = load_config()
    db = f"sqlite:///{tmp_path}/study.db"
    st = Store(db)
    st.create_participant("person-1", "tok", lambda n: plan_for(cfg, n), condition_order, lambda: "CODE",
                          lambda n: condition_for(cfg, n))
    st.close()
    with pytest.raises(StudyDBError, match="1 participant.* not simulated"):
        simulate(1, db)
    assert len(load_tidy(db)["participants"]) == 1  # untouched


def test_default_databases_live_in_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    study = default_study_db()
    assert study == f"sqlite:///{tmp_path}/cache/study/study.db"
    first = new_simulation_db(3)
    assert first.startswith(f"sqlite:///{tmp_path}/cache/study/simulated/seed3-") and first != study
    Path(first.removeprefix("sqlite:///")).touch()
    assert new_simulation_db(3) != first  # a new run never reuses an earlier run's database
