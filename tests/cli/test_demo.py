"""``mesh demo --short`` runs from a checkout and leaves it clean; ``mesh watch``, ``mesh demo`` and ``mesh
play`` refuse bad names in one line (status 2) before anything heavy loads; the light name list
(mesh.cli.agent_names) is the registry's."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mesh.cli import agent_names

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("torch", "numba", "sklearn", "starlette", "matplotlib")


def _git_status() -> str:
    return subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT, capture_output=True,
                          text=True, check=True).stdout


@pytest.mark.skipif(not (ROOT / ".git").exists(), reason="not a git checkout")
def test_the_short_demo_runs_from_the_checkout_and_leaves_it_clean(tmp_path):
    before = _git_status()
    env = {**os.environ, "MESH_CACHE": str(tmp_path)}
    env.pop("MESH_TEST_LEDGER", None)
    done = subprocess.run([sys.executable, "-m", "mesh", "demo", "--short"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    out = done.stdout
    # a line per game (partner, belief, soups), a table per layout, the short verdict
    assert "MESH               with gt:cook4 (cook)" in out and "belief cook " in out and "soups " in out
    assert "baseline           with gt:server4 (server)" in out and "no belief" in out
    assert "adaptive cook      with left-onion-test0 (left-onion)" in out
    assert out.count("soups per game") >= 2 and "In short:" in out
    assert "MESH's belief named the partner's class after 10 s in 2 of 2 games" in out
    folder = tmp_path / "demo"
    names = {p.name for p in folder.iterdir()}
    assert {"frame.png", "belief-asymmetric_advantages.png", "belief-signal_split.png",
            "summary-asymmetric_advantages.json", "mesh-with-gt-cook4-asymmetric_advantages.gif"} <= names
    assert _git_status() == before  # nothing written into the checkout
    assert (tmp_path / "test_ledger.jsonl").is_file()  # the test split's note went to the user's cache


def _refused(*command_lines: list[str]) -> tuple[list[tuple[int, str]], set[str]]:
    """Each ``mesh ARGS`` run in one fresh interpreter: its (exit status, stderr) and the modules loaded after all."""
    code = ("import sys, io, contextlib\nfrom mesh.cli import main\n"
            "for words in [a.split() for a in sys.argv[1:]]:\n"
            "    err = io.StringIO()\n"
            "    with contextlib.redirect_stderr(err):\n"
            "        try:\n            main(words)\n            status = 0\n"
            "        except SystemExit as done:\n            status = done.code\n"
            "    print(status, repr(err.getvalue()))\n"
            "print(' '.join(sys.modules))")
    done = subprocess.run([sys.executable, "-c", code, *(" ".join(c) for c in command_lines)], cwd=ROOT,
                          capture_output=True, text=True, check=True)
    lines = done.stdout.strip().split("\n")
    results = []
    for line in lines[:-1]:
        status, _, text = line.partition(" ")
        results.append((int(status), eval(text)))  # noqa: S307 - the repr printed just above
    return results, set(lines[-1].split())


def test_bad_names_are_refused_in_one_line_before_anything_heavy_loads(tmp_path):
    lines = [
        ["watch", "--agent", "nope", "--partner", "gt:test", "--layout", "cramped_room"],
        ["watch", "--agent", "gt-adapt", "--partner", "gt:nobody", "--layout", "cramped_room"],
        ["watch", "--agent", "gt-adapt", "--partner", "gt:test", "--layout", "nowhere"],
        ["watch", "--agent", "signal-cook:adaptive", "--partner", "gt:test", "--layout", "cramped_room"],
        ["watch", "--agent", "signal-cook:dice", "--partner", "signal:test", "--layout", "signal_split"],
        ["watch", "--agent", "baseline", "--partner", "signal:test", "--layout", "signal_split"],
        ["watch", "--agent", "signal-cook:coin", "--partner", "signal:test", "--layout", "signal_split",
         "--agent-index", "1"],
        ["watch", "--agent", "gt-adapt", "--partner", "gt:test", "--layout", "cramped_room", "--beside", "basline"],
        ["demo", "--layout", "nowhere"],
        ["demo", "--layout", "signal_split"],
        ["play", "--agent", "nope"],
        ["play", "--partner", "gt:server99", "--layout", "cramped_room"],
        ["play", "--layout", "signal_split"],
        ["watch", "--agent", "handover-cook:dice", "--partner", "handover:test", "--layout", "handover_wall"],
        ["watch", "--agent", "signal-cook:adaptive", "--partner", "handover:test", "--layout", "handover_wall"],
        ["watch", "--agent", "handover-cook:top", "--partner", "handover:test", "--layout", "handover_tall",
         "--agent-index", "1"],
        ["demo", "--layout", "handover_wide"],
        ["play", "--layout", "handover_corners"],
    ]
    results, loaded = _refused(*([*c, "--out", str(tmp_path / "o")] if c[0] != "play" else c for c in lines))
    for words, (status, err) in zip(lines, results, strict=True):
        assert status == 2, (words, status, err)
        assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err, (words, err)
    assert "unknown agent 'nope'" in results[0][1] and "no ground-truth partner 'nobody'" in results[1][1]
    assert "plays only on the hidden-order kitchens" in results[3][1]
    assert "unknown cook mode 'dice'" in results[4][1] and "the agent is chef 0" in results[6][1]
    assert "unknown cook mode 'dice'; the modes are matched:0, matched:1, top, bottom," in results[13][1]
    assert "plays only on the hidden-order kitchens (signal_split" in results[14][1]
    assert "handover kitchen handover_tall the agent is chef 0" in results[15][1]
    assert "a testbed kitchen" in results[16][1] and "testbed's kitchens (handover_corners)" in results[17][1]
    assert not {m.split(".")[0] for m in loaded} & set(HEAVY)
    assert not (tmp_path / "o").exists()


def test_the_light_name_list_is_the_registrys():
    from mesh.agents.registry import agent_names as registered
    from mesh.experiments.hidden.cooks import MODES
    from mesh.experiments.hidden.family import LAYOUTS
    from mesh.experiments.hidden.handover.cooks import MODES as HANDOVER_MODES

    assert set(agent_names.LIBRARY_FORMS) | set(agent_names.HIDDEN_FORMS) == set(registered())
    assert agent_names.HIDDEN_LAYOUTS == LAYOUTS
    assert {m.replace("<c>", "0") for m in MODES} | {"matched:1"} == set(agent_names.COOK_MODES)
    assert {m.replace("<c>", "0") for m in HANDOVER_MODES} | {"matched:1"} == set(agent_names.HANDOVER_COOK_MODES)
    for name in ("gt-adapt", "gt:cook4", "gt:test", "baseline", "greedy:0.1", "bc:0", "h_chef:asymmetric_advantages-test-17:0"):
        assert agent_names.problem(name, "asymmetric_advantages") is None, name
    for name in ("signal:test", "signal:left-tomato-test4", "signal-cook:oracle:50", "hidden-adapt", "greedy"):
        assert agent_names.problem(name, "signal_split") is None, name
    for name in ("handover:test", "handover:bottom-taker-train3", "handover-switch:validation",
                 "handover-cook:oracle:50", "handover-cook:bottom", "hidden-adapt", "hidden_br:1", "greedy"):
        assert agent_names.problem(name, "handover_wall") is None, name
    assert "plays only on the handover kitchens" in agent_names.problem("handover-cook:top", "signal_split")
    assert not agent_names.keeps_belief("signal-cook:coin") and agent_names.keeps_belief("signal-cook:adaptive")
    assert not agent_names.keeps_belief("handover-cook:top") and agent_names.keeps_belief("handover-cook:oracle:9")


def test_mesh_play_serves_its_page_before_torch_loads():
    """What ``mesh play`` imports before it prints its URL (the web server, the page's app, the socket)
    loads no torch (seconds of import): the agents load behind the page, which answers at once."""
    code = ("import sys, uvicorn\nfrom mesh.study.play_server import PlayChoices, create_play_app\n"
            "from mesh.study.sockets import bind_socket, socket_url\nprint(' '.join(sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert not {m.split(".")[0] for m in done.stdout.split()} & {"torch", "sklearn", "matplotlib"}
