"""Every round records the hash of the library files its agent was really built from: never
``unknown`` for a learned agent, ``builtin`` for a scripted one, the output library's copy (the
cache, ``mesh train --out``) where it has one, and the same hash in the server's start record and in
the exported rounds."""

from __future__ import annotations

import json
import re
import shutil

import pytest
import sqlalchemy as sa
from study_helpers import run_bot

from mesh.agents.registry import agent_layouts, agent_names
from mesh.env.layout import load_layout
from mesh.errors import ArtifactError
from mesh.policies import artifacts
from mesh.policies.population import load_population
from mesh.study.agent_files import BUILTIN, UNKNOWN, agent_hash, build_agent, files_hash
from mesh.study.export import load_tidy
from mesh.study.game import Game

SCRIPTED = {"random", "stay", "greedy", "signal", "signal-switch", "signal-cook", "handover", "handover-switch",
            "handover-cook"}
HEX16 = re.compile(r"[0-9a-f]{16}")


def _instance(name: str, layout: str) -> str:
    """A buildable agent name for a registered name (prefixed names get their first member)."""
    if name == "h_chef":
        return "h_chef:" + load_population(layout).names[0]
    return {"bc": "bc:0", "strategy": "strategy:0", "gt_br": "gt_br:0", "gt": "gt:test", "hidden_br": "hidden_br:0",
            "signal": "signal:test", "signal-switch": "signal-switch:test",
            "signal-cook": "signal-cook:adaptive", "handover": "handover:test", "handover-switch": "handover-switch:test",
            "handover-cook": "handover-cook:adaptive"}.get(name, name)


@pytest.fixture(scope="module")
def stand_in_library(tmp_path_factory):
    """A library holding the hidden-order testbed's trained cooks on signal_split, each a copy of the
    shipped cramped_room baseline's weights, and MESH-from-data's recognition record with a BC model per
    found strategy, copies of the shipped BC models (built and hashed, never played): the testbed ships none."""
    root = tmp_path_factory.mktemp("library")
    src = artifacts.pretrained_root() / "train" / "cramped_room"
    dst = root / "train" / "signal_split"
    dst.mkdir(parents=True)
    for name in ("hidden_br_0", "hidden_br_1", "hidden_generalist", "hidden_history"):
        shutil.copy(src / "baseline.pt", dst / f"{name}.pt")
    for j in (0, 1):
        shutil.copy(src / f"bc_{j}.pt", dst / f"hidden_bc_{j}.pt")
    (dst / "hidden_recognition.json").write_text(json.dumps({"k": 2, "responses": ["hidden_br_0", "hidden_br_1"]}))
    return root


@pytest.mark.parametrize("name", agent_names())
def test_no_agent_says_unknown(name, stand_in_library):
    layout = load_layout((agent_layouts(name) or ("cramped_room",))[0])  # the testbed's agents: their kitchens
    try:
        agent, files = build_agent(_instance(name, layout.name), layout)
    except ArtifactError:  # the testbed's trained cooks where `mesh run hidden-train` has not run
        assert name.startswith("hidden")
        agent, files = build_agent(_instance(name, layout.name), layout, library=stand_in_library)
        assert all(f.parent == stand_in_library / "train" / "signal_split" for f in files)
        if name.startswith("hidden-mesh"):  # MESH from data: its recognition record is hashed with its models
            assert {"hidden_recognition.json", "hidden_bc_0.pt", "hidden_bc_1.pt"} <= {f.name for f in files}
    h = agent_hash(agent, files)
    assert h != UNKNOWN, name
    if name in SCRIPTED:
        assert h == BUILTIN and files == []
    else:
        assert HEX16.fullmatch(h), (name, h)
        assert files and all(f.is_file() for f in files)
        assert h == files_hash(files)


def test_the_hash_is_of_the_copy_the_agent_was_loaded_from(tmp_path):
    """A `mesh train --out DIR` library (read before the shipped one) holding another baseline: the
    baseline is built from that file, and its hash says so; the MoE agent beside it still reads the
    shipped strategies."""
    layout = load_layout("cramped_room")
    shipped_agent, shipped_files = build_agent("baseline", layout)
    shipped = agent_hash(shipped_agent, shipped_files)
    src = artifacts.pretrained_root() / "train" / "cramped_room"
    dst = tmp_path / "train" / "cramped_room"
    dst.mkdir(parents=True)
    shutil.copy(src / "baseline-s1.pt", dst / "baseline.pt")  # another training seed's weights
    shutil.copy(src / "baseline-s1.json", dst / "baseline.json")
    agent, files = build_agent("baseline", layout, library=tmp_path)
    moe, moe_files = build_agent("mesh", layout, library=tmp_path)
    # a round's game hashes the files its own agent was built from (the shipped library), and stores that hash
    game = Game(round_id=1, participant_id=1, stage_index=0, stage={"kind": "round"}, layout="cramped_room",
                agent="baseline", agent_index=1, n_steps=3, step_s=0.15, rules="2019", seed=0,
                send=lambda _m: None)
    assert files == [dst / "baseline.pt", dst / "baseline.json"]
    assert agent_hash(agent, files) not in (shipped, UNKNOWN)
    assert game.agent_hash == shipped == game.summaries()[0][1]["agent_hash"]
    assert all(f.parent == src for f in moe_files) and agent_hash(moe, moe_files) == agent_hash(*build_agent("mesh", layout))


def test_a_server_records_the_hash_of_the_agents_it_plays(make_server):
    srv = make_server(agents=["mesh", "baseline"], layouts=["cramped_room"], tutorial=False)
    res = run_bot(srv.base, "hash-1", label_agents={})
    assert res.completed, res.error
    layout = load_layout("cramped_room")
    expected = {name: agent_hash(*build_agent(name, layout)) for name in ("mesh", "baseline")}
    assert all(HEX16.fullmatch(h) for h in expected.values()) and expected["mesh"] != expected["baseline"]
    rounds = load_tidy(srv.db_url)["rounds"]
    assert len(rounds) == 2
    assert dict(zip(rounds["agent"], rounds["agent_hash"], strict=True)) == expected
    eng = sa.create_engine(srv.db_url)
    with eng.connect() as c:
        recorded = json.loads(c.execute(sa.text("select agent_hashes from server_runs")).scalar_one())
    eng.dispose()
    assert recorded == {f"{name}@cramped_room": h for name, h in expected.items()}  # no tutorial here: no stay


def test_a_study_records_the_hashes_of_its_own_agents_only(monkeypatch):
    """What another study warmed up in the same process neither stands in for this one's agents nor is
    recorded beside them."""
    from mesh.study import warmup
    from mesh.study.config import load_config

    cfg = load_config(agents=["mesh", "baseline"], layouts=["cramped_room"], tutorial=False)
    monkeypatch.setattr(warmup, "WARM", {"greedy@cramped_room": BUILTIN, "mesh@cramped_room": "a" * 16})
    assert warmup.hashes_for(cfg) is None  # baseline not built yet: the server warms up first
    warmup.WARM["baseline@cramped_room"] = "b" * 16
    assert warmup.hashes_for(cfg) == {"mesh@cramped_room": "a" * 16, "baseline@cramped_room": "b" * 16}
