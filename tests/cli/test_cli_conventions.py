"""Small conventions of the command line: help without fake values, --json listings, choices as usage errors."""

from __future__ import annotations

import json

import pytest

from mesh.cli import main
from tests.cli.test_cli_errors import COMMANDS


def _run(args: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as stop:
        main(args)
    out, err = capsys.readouterr()
    return stop.value.code, out, err


@pytest.mark.parametrize("path", [p for p, _ in COMMANDS], ids=[" ".join(p) for p, _ in COMMANDS])
def test_help_shows_no_type_after_flags(path, capsys):
    code, out, _ = _run([*path, "--help"], capsys)
    assert code == 0 and "--help" in out and "<bool>" not in out


PROTOCOL_COMMANDS = [p for p, c in COMMANDS if any("--protocol" in getattr(x, "opts", ()) for x in c.params)]


def test_protocol_commands_found():
    assert {"evaluate", "strategies show", "strategies fit", "data subtasks", "train"} <= {
        " ".join(p) for p in PROTOCOL_COMMANDS}


@pytest.mark.parametrize("path", PROTOCOL_COMMANDS, ids=[" ".join(p) for p in PROTOCOL_COMMANDS])
def test_a_bad_protocol_is_a_usage_error(path, capsys):
    required = {"evaluate": ["--agent", "bc_all", "--partner", "h_proxy", "--all"],
                "run bc-models": ["--layout", "cramped_room"], "run irl-rewards": ["--layout", "cramped_room"],
                "strategies show": ["cramped_room"], "strategies assign": ["--layout", "cramped_room"]}
    code, out, err = _run([*path, *required.get(" ".join(path), []), "--protocol", "nope"], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("error: Invalid value for '--protocol': 'nope' is not one of ")


def test_data_list_json(capsys):
    code, out, _ = _run(["data", "list", "--layout", "cramped_room", "--json"], capsys)
    rows = json.loads(out)
    assert code == 0 and len(rows) == 16 and {r["layout"] for r in rows} == {"cramped_room"}
    assert {"trial_id", "split", "steps", "score", "soups"} <= set(rows[0])
    assert all(r["score"] == 5 * r["soups"] for r in rows)  # the recorded score, 5 per soup


def test_strategies_show_defaults_to_the_library_protocol(capsys):
    _, default, _ = _run(["strategies", "show", "cramped_room", "--json"], capsys)
    _, train, _ = _run(["strategies", "show", "cramped_room", "--json", "--protocol", "train"], capsys)
    assert json.loads(default)["protocol"] == "train" and default == train


def test_evaluate_prints_the_fluency_of_the_games(capsys):
    code, out, _ = _run(["evaluate", "--agent", "random", "--partner", "stay", "--layout", "cramped_room", "--games", "2",
                         "--agent-index", "0", "--horizon", "40"], capsys)
    first, fluency = out.splitlines()
    assert code == 0 and first.startswith("cramped_room") and "agent=random (chef 0) partner=stay" in first
    # the stay partner never acts: idle the whole game (40 steps of 0.15 s), never active with the agent
    assert fluency == fluency.rstrip() and fluency.startswith("  fluency per game: the partner idle 6.0 s, ")
    assert ", both active 0.0 s, " in fluency
