"""A handover kitchen of the testbed in a real headless Chromium: the study plays one round of
handover_wall beside the adaptive scripted cook; the participant takes the partner's seat (chef 1)
whatever agent_index says, the page gets no order, and the export's round and trial say the layout,
the agent's seat (chef 0, where the cook fetched onions) and replay exactly."""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from pathlib import Path

import httpx
import numpy as np
import pandas as pd
from study_helpers import (
    ADMIN,
    CHROMIUM,
    CHROMIUM_ARGS,
    EXPORT_HANG_GUARD_S,
    browser_marks,
    play_round,
    ws_messages,
)

from mesh.data.replay import replay_trial
from mesh.data.trials import read_store
from mesh.env.state import ONION, STAY
from mesh.study.browser_flow import consent_to_game

pytestmark = browser_marks()
N_STEPS = 30
STUDY = {"step_ms": 100.0, "round_s": N_STEPS * 0.1, "tutorial": False, "demographics": False,
         "device_check": False, "layouts": ["handover_wall"], "agents": ["handover-cook:adaptive"], "labels": ["A"],
         "agent_index": 1, "flush_s": 0.2}


def test_the_participant_is_the_partner_of_handover_wall_beside_the_adaptive_cook(make_server):
    from playwright.sync_api import sync_playwright

    srv = make_server(**STUDY)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        page = browser.new_context(viewport={"width": 1100, "height": 900}).new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        got = ws_messages(page)
        consent_to_game(page, srv.base + "/?pid=handover-partner")
        page.click("#start-round")
        page.wait_for_selector("#start-round", state="hidden", timeout=15000)
        play_round([page])
        browser.close()
    assert not errors, errors
    (hello,) = [json.loads(m) for m in got if json.loads(m)["type"] == "round"]
    assert hello["layout"]["name"] == "handover_wall" and hello["agent_index"] == 0 and hello["human_index"] == 1
    assert "sees_order" not in hello
    frames = [json.loads(m) for m in got if json.loads(m)["type"] == "s"]
    assert len(frames) > 20 and not any("order" in f for f in frames)

    r = httpx.get(srv.base + "/admin/export.zip", headers={"Authorization": f"Bearer {ADMIN}"},
                  timeout=EXPORT_HANG_GUARD_S)
    assert r.status_code == 200
    z = zipfile.ZipFile(io.BytesIO(r.content))
    rounds = pd.read_csv(z.open("rounds_raw.csv"))
    assert list(rounds["layout"]) == ["handover_wall"] and list(rounds["agent"]) == ["handover-cook:adaptive"]
    assert list(rounds["agent_index"]) == [0]
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "trials.npz").write_bytes(z.read("trials.npz"))
        (trial,) = read_store(Path(tmp) / "trials.npz")
    assert trial.layout == "handover_wall" and trial.n_steps == N_STEPS and not trial.has_orders
    rep = replay_trial(trial)
    assert rep.state_match.all() and rep.reward_match.all()
    assert (trial.states.held[:, 0] == ONION).any()  # chef 0, the cook, fetched an onion
    assert np.count_nonzero(trial.actions[:, 1] != STAY) > 3  # chef 1 moved by the participant's keys
