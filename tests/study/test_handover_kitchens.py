"""The testbed's handover kitchens (handover_*) in the study: the agent always in chef 0's seat (the
cook), a handover partner refused as the agent, the warm-up, the events a simulated participant's
agent observes, and a mixed study end to end: `mesh study simulate` (human-agent rounds with the
scripted cooks and a human-human round), `mesh data import --study` and `mesh data verify`."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sqlalchemy as sa
from typer.testing import CliRunner

from mesh.agents import make_agent
from mesh.cli import app
from mesh.data.replay import replay_trial
from mesh.data.trials import load_trials
from mesh.env import events as ev
from mesh.env.engine import Engine
from mesh.env.layout import load_layout
from mesh.env.state import EAST, INTERACT, ONION, STAY, WEST
from mesh.experiments.hidden.handover.kitchens import kitchen
from mesh.experiments.hidden.handover.partners import styles_of
from mesh.study.bot import DEFAULT_HUMAN_AGENT, HANDOVER_AGENTS, Bot
from mesh.study.config import load_config
from mesh.study.design import plan_for, plan_report
from mesh.study.errors import StudyConfigError
from mesh.study.frame_events import FrameStepper
from mesh.study.runner import dump_toml
from mesh.study.warmup import WARM, warm_up

COOKS = {"layouts": ["handover_wall", "handover_tall"], "agents": ["handover-cook:adaptive", "handover-cook:coin"],
         "labels": ["A", "B"]}


def test_a_handover_kitchen_seats_the_agent_in_chef_0_and_refuses_a_partner_there():
    cfg = load_config(None, **{**COOKS, "layouts": ["handover_wall", "cramped_room"]}, agent_index=1)
    assert cfg.agent_seat("handover_wall", 1) == 0 and cfg.agent_seat("cramped_room", 1) == 1
    assert cfg.orders_for("handover_wall") is None  # no orders on these kitchens
    rounds = {(s["layout"], s["agent_index"]) for s in plan_for(cfg, 0) if s["kind"] == "round"}
    assert rounds == {("handover_wall", 0), ("cramped_room", 1)}

    rep = plan_report(load_config(None, **COOKS), 8)  # the cooks always in chef 0: still balanced
    assert all(rep["balanced"].values()) and {s["agent_index"] for p in rep["plans"] for s in p["rounds"]} == {0}
    with pytest.raises(StudyConfigError, match="on handover kitchens the agent is always chef 0"):
        load_config(None, **COOKS, counterbalance_agent_index=True)
    for partner in ("handover:train", "handover-switch:test"):
        with pytest.raises(StudyConfigError, match=f"agent '{partner}' on handover_wall: .* is a partner"):
            load_config(None, **{**COOKS, "agents": ["handover-cook:coin", partner]})
    with pytest.raises(StudyConfigError, match="agent 'handover:train' on handover_tall"):
        load_config(None, **COOKS, tutorial_layout="handover_tall", tutorial_agent="handover:train")
    # a partner is fine where no agent rounds are played (pairs only), or on the other kitchens
    load_config(None, mode="human-human", layouts=["handover_wall"], agents=["handover:train"], labels=["A"])


def test_the_warm_up_builds_and_steps_the_cooks_in_chef_0():
    cfg = load_config(None, **COOKS, tutorial_layout="handover_tall", tutorial_agent="handover-cook:matched:1")
    seen: list[str] = []
    warm_up(cfg, seen.append)
    assert {f"{a}@{lay}" for a in COOKS["agents"] for lay in COOKS["layouts"]} <= set(WARM)
    assert "handover-cook:matched:1@handover_tall" in WARM and len(seen) == 5


def test_a_bot_plays_the_partner_and_its_cook_reads_the_steps_events():
    lay = load_layout("handover_wall")
    k = kitchen("handover_wall")
    bot = Bot("http://127.0.0.1:1")
    assert bot.agent_name(lay, 1) == HANDOVER_AGENTS[1] == "handover:train"
    assert bot.agent_name(lay, 0) == HANDOVER_AGENTS[0] == "handover-cook:adaptive"
    assert bot.agent_name(load_layout("cramped_room"), 1) == DEFAULT_HUMAN_AGENT
    assert Bot("http://127.0.0.1:1", human_agent="random").agent_name(lay, 1) == "random"
    # the partner a bot plays: one training style, drawn once per bot (both conventions among the bots)
    played = [Bot("http://127.0.0.1:1", seed=s).played_name(lay, 1) for s in range(8)]
    train = {f"handover:{st.name}" for st in styles_of("train")}
    assert set(played) <= train and {p.split(":")[1].split("-")[0] for p in played} == {"top", "bottom"}
    assert bot.played_name(lay, 1) == bot.played_name(load_layout("handover_tall"), 1) == played[0]
    assert bot.played_name(lay, 0) == HANDOVER_AGENTS[0]
    assert Bot("http://127.0.0.1:1", human_agent="random").played_name(lay, 1) == "random"

    eng, stepper = Engine(lay), FrameStepper(lay)
    top = k.handover[0]
    before = eng.reset(1)
    x, y = lay.xy(top)
    before.pos[0, 1], before.ori[0, 1] = lay.cell(x + 1, y), WEST  # the partner faces the top counter
    before.obj[0, top] = ONION
    took = before.copy()
    eng.step(took, np.array([[STAY, INTERACT]]))
    res = stepper.between(before, took, own=1, own_action=INTERACT)
    assert res.events.code[0, 1] == ev.EV_PICKUP_ONION_COUNTER and res.events.cell[0, 1] == top
    assert not hasattr(res, "right")  # no orders: the engine's result

    agent = make_agent(HANDOVER_AGENTS[0], lay, seed=0)  # the cook a bot plays in chef 0's seat
    agent.reset(lay, 0)
    agent.act(before, None)
    agent.observe(None, res)
    pot = k.pots[0]
    px, py = lay.xy(pot)
    at_pot = took.copy()
    at_pot.pos[0, 1], at_pot.ori[0, 1] = lay.cell(px - 1, py), EAST  # carried to the top pot
    potted = at_pot.copy()
    eng.step(potted, np.array([[STAY, INTERACT]]))
    used = stepper.between(at_pot, potted, own=0, own_action=STAY)
    assert used.events.code[0, 1] == ev.EV_POT_ONION
    agent.act(at_pot, None)
    agent.observe(None, used)
    assert agent.beliefs()[0, 0] > 0.9  # an onion from the top counter went into a pot: a top-taker
    assert agent.choice().tolist() == [0]


STUDY = {"mode": "mixed", "layouts": ["handover_wall"], "pair_layouts": ["handover_wall"],
         "agents": ["handover-cook:adaptive", "handover-cook:coin"], "labels": ["A", "B"], "tutorial": False,
         "round_s": 30.0}  # 200 steps: the first soup comes after about 110


def _run(*args: str) -> dict:
    res = CliRunner().invoke(app, list(args))
    assert res.exit_code == 0, (args, res.output, res.exception)
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_a_handover_study_is_simulated_imported_and_replays(tmp_path, monkeypatch):
    monkeypatch.setenv("MESH_CACHE", str(tmp_path / "cache"))
    config = tmp_path / "study.toml"
    config.write_text(dump_toml(STUDY), encoding="utf-8")
    db = f"sqlite:///{tmp_path}/ho.db"
    sim = _run("study", "simulate", "--config", str(config), "--participants", "2", "--concurrency", "2",
               "--db", db, "--seed", "4", "--json")
    assert sim["completed"] == 2 and sim["rounds"] == 6  # one pair game (a round each) and 2 x 2 with cooks
    assert sim["zero_soup_rounds"] < 6

    eng = sa.create_engine(db)
    with eng.connect() as c:
        rounds = c.execute(sa.text("select r.id, p.pid, r.round_index, r.layout, r.agent, r.agent_index, r.soups "
                                   "from rounds r join participants p on p.id = r.participant_id "
                                   "where r.status = 'done' and r.kind = 'round'")).all()
        last = {r.id: json.loads(c.execute(sa.text("select beliefs from steps where round_id = :r order by t desc "
                                                   "limit 1"), {"r": r.id}).scalar()) for r in rounds}
    eng.dispose()
    assert len(rounds) == 4 and {r.layout for r in rounds} == {"handover_wall"}
    assert {r.agent_index for r in rounds} == {0}  # the cook's seat; the bots played the partner in chef 1's

    imp = _run("data", "import", "--study", db, "--name", "ho", "--rounds", "all", "--json")
    assert imp["trials"] == 5 and imp["layouts"] == {"ho_handover_wall": 5}
    trials = {t.trial_id: t for t in load_trials(layouts=["ho_handover_wall"])}
    assert sum("-pair-" in i for i in trials) == 1 and not any(t.has_orders for t in trials.values())
    assert all(t.n_steps == 200 for t in trials.values()) and sum(t.soups for t in trials.values()) > 0
    ver = _run("data", "verify", "--layout", "ho_handover_wall", "--json")
    assert ver["trials"] == 5 and ver["failures"] == [] and ver["matched"] == ver["transitions"] == 1000
    assert ver["serve_count_matches_score"] == 5
    assert not (tmp_path / "cache" / "sources").exists()  # an imported kitchen alone: no 2019 trials fetched

    # The bots played handover partners: each took onions into the pots from one handover counter only
    # (its convention, the same in both its rounds; the two bots differ) and cleared misplaced ones away.
    k = kitchen("handover_wall")
    onions = {i: partner_onions(t, k) for i, t in trials.items()}
    assert all(len(used) == 1 for used, _ in onions.values()), onions
    assert sum(cleared for _, cleared in onions.values()) > 0
    convention = {}
    for r in rounds:
        (counter,) = onions[f"ho_handover_wall-study-{r.pid}-{r.round_index}"][0]
        convention.setdefault(r.pid, set()).add(k.handover.index(counter))
        if r.agent == "handover-cook:adaptive" and r.soups > 0:  # the cook read it from the game's events
            assert max(last[r.id]) > 0.9 and int(np.argmax(last[r.id])) == k.handover.index(counter)
    assert sorted(tuple(v) for v in convention.values()) == [(0,), (1,)]


def partner_onions(trial, k) -> tuple[set[int], int]:
    """The divider counters chef 1 took the onions it put into pots from, and how many onions it put on
    its own counters (cleared away), in the replay of ``trial`` on kitchen ``k``."""
    ev_ = replay_trial(trial).result.events
    held, used, cleared = None, set(), 0
    for code, cell in zip(ev_.code[:, 1].tolist(), ev_.cell[:, 1].tolist(), strict=True):
        if code == ev.EV_PICKUP_ONION_COUNTER:
            held = cell if cell in k.divider else None
        elif code == ev.EV_POT_ONION:
            used |= {held} if held is not None else set()
            held = None
        elif code == ev.EV_PLACE_ONION_COUNTER:
            cleared += cell in k.discard
            held = None
    return used, cleared
