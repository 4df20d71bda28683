"""Bad names and values are refused before anything heavy loads: one line, status 2 (usage) or 1 (other).

Agent names (and their ``:<k>``, ``gt:``, ``h_chef:`` forms) are checked from a table and the library's
small JSON manifests (:func:`mesh.cli.options.agent_problem`); the table must say what the registry says.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from mesh.cli import main
from mesh.cli.options import AGENT_FORMS, AGENT_LAYOUTS, HIDDEN_KITCHENS, _library_roots, agent_problem

HEAVY = ("torch", "numba", "sklearn", "sqlalchemy", "pandas", "statsmodels", "starlette")


def _run(args: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as stop:
        main(args)
    out, err = capsys.readouterr()
    return stop.value.code, out, err


@pytest.fixture
def store(tmp_path, monkeypatch):
    """A cache whose trial store holds two trials (the store's index alone: what the trial id check reads)."""
    monkeypatch.setenv("MESH_CACHE", str(tmp_path))
    meta = {"version": 1, "trials": [{"trial_id": "cramped_room-train-1"}, {"trial_id": "cramped_room-train-3"}]}
    np.savez(tmp_path / "trials-v1.npz", meta=np.array(json.dumps(meta)))
    return tmp_path


EVALUATE = ["evaluate", "--partner", "h_proxy", "--layout", "cramped_room", "--agent"]
REFUSALS = [  # (arguments, status, what the one line says)
    ([*EVALUATE, "nosuch"], 2, "unknown agent 'nosuch'; the agents are baseline, baseline+1M, bc:<k>"),
    ([*EVALUATE, "strategy:5"], 2, "'strategy:5' does not exist on cramped_room: it has 2 train strategies, "
                                   "so strategy:0 and strategy:1."),
    ([*EVALUATE, "bc:9"], 2, "so bc:0 and bc:1."),
    ([*EVALUATE, "gt_br:7"], 2, "style classes of the ground-truth pool, so gt_br:0 and gt_br:1."),
    ([*EVALUATE, "baseline", "--train-seed", "9"], 2, "no policy on cramped_room was trained with seed 9 (protocol "
     "train; the library has seeds 0, 1, 2); `mesh train --layout cramped_room --protocol train --stage ppo --ppo-seed 9`"),
    ([*EVALUATE, "strategy"], 2, "agent 'strategy' needs strategy:<k>, e.g. strategy:0."),
    ([*EVALUATE, "strategy:one"], 2, "the part after the colon is an index"),
    ([*EVALUATE, "baseline:3"], 2, "agent 'baseline' takes nothing after a colon"),
    ([*EVALUATE, "greedy:2"], 2, "a share of random moves from 0 to 1"),
    ([*EVALUATE, "signal-cook:adaptive"], 2, "agent 'signal-cook' plays only on signal_split, signal_corridor, "
                                             "signal_ring, signal_room (not cramped_room)"),
    (["evaluate", "--agent", "signal-cook", "--partner", "signal:test", "--all"], 2,
     "agent 'signal-cook' needs signal-cook:<mode>, e.g. signal-cook:adaptive."),
    (["evaluate", "--agent", "hidden_br:2", "--partner", "signal:test", "--layout", "signal_room"], 2,
     "hidden_br:0 or hidden_br:1."),
    (["evaluate", "--agent", "baseline", "--partner", "signal:test", "--layout", "signal_split"], 2,
     "agent 'baseline' does not play on the hidden-order kitchen signal_split; there the agents are"),
    (["evaluate", "--agent", "signal-cook:dice", "--partner", "signal:test", "--layout", "signal_split"], 2,
     "unknown cook mode 'dice'; the modes are matched:0, matched:1,"),
    (["evaluate", "--agent", "signal-cook:adaptive", "--partner", "signal-switch:left-onion-test9x", "--layout",
      "signal_split"], 2, "unknown signalling partner 'left-onion-test9x'"),
    (["evaluate", "--agent", "handover-cook:dice", "--partner", "handover:test", "--layout", "handover_wall"], 2,
     "unknown cook mode 'dice'; the modes are matched:0, matched:1, top, bottom, coin, adaptive, permuted, "
     "oracle:<t>."),
    (["evaluate", "--agent", "handover-cook:onion", "--partner", "handover:test", "--layout", "handover_tall"], 2,
     "unknown cook mode 'onion'"),
    (["evaluate", "--agent", "handover-cook:adaptive", "--partner", "handover-switch:left-onion-test0", "--layout",
      "handover_wide"], 2, "unknown handover partner 'left-onion-test0'; name a split (train, validation, test) or "
                           "a style (top-taker-test0, bottom-taker-train3, ...)."),
    (["evaluate", "--agent", "handover-cook:adaptive", "--partner", "signal:test", "--layout", "handover_wall"], 2,
     "agent 'signal' plays only on signal_split, signal_corridor, signal_ring, signal_room (not handover_wall)"),
    (["evaluate", "--agent", "mesh", "--partner", "handover:test", "--layout", "handover_corners"], 2,
     "agent 'mesh' does not play on the handover kitchen handover_corners; there the agents are handover:<split|style>, "
     "handover-cook:<mode>, handover-switch:<split|style>, hidden-adapt,"),
    (["evaluate", "--agent", "baseline", "--partner", "h_proxy", "--layout", "no-such-kitchen.layout"], 2, "layout file 'no-such-kitchen.layout' does not exist."),
    (["evaluate", "--agent", "baseline", "--layout", "cramped_room", "--partner", "h_chef:nosuch:0"], 2,
     "Invalid value for '--partner': no held-out chef 'nosuch:0' on cramped_room"),
    (["evaluate", "--agent", "baseline", "--layout", "cramped_room", "--partner", "gt:nosuch"], 2,
     "no ground-truth partner 'nosuch' on cramped_room; use gt:<split> (train, validation, test, irl)"),
    ([*EVALUATE, "baseline", "--agent-index", "2"], 2, "a chef is 0 or 1 (the engine's player index)."),
    ([*EVALUATE, "baseline", "--all"], 2, "give exactly one of --layout NAME or --all."),
    (["strategies", "show", "kitchen"], 2, "no train strategies of 'kitchen'; the fitted layouts are "
                                           "asymmetric_advantages"),
    (["strategies", "assign", "--layout", "kitchen"], 2, "unknown layout 'kitchen'; the layouts of the 2019 trials"),
    (["strategies", "fit", "--layout", "kitchen"], 2, "(with --input, the layouts of your file)."),
    (["strategies", "fit", "--layout", "cramped_room", "--input", "no-such-events.csv"], 2,
     "Invalid value for '--input'"),
    (["strategies", "fit", "--layout", "cramped_room", "--representation", "words"], 2, "'words' is not one of"),
    (["data", "list", "--layout", "kitchen"], 2, "unknown layout 'kitchen'; the trials cover cramped_room"),
    (["data", "verify", "--layout", "kitchen"], 2, "(see `mesh data list`)."),
    (["data", "subtasks", "--layout", "kitchen"], 2, "unknown layout 'kitchen'"),
    (["data", "import", "--name", "lab"], 2, "--name goes with --study DB_URL."),
    (["data", "import", "--study", "sqlite:///no-such-study.db"], 2, "Invalid value for '--study': the study "
                                                                     "database 'no-such-study.db' does not exist."),
    (["train", "--layout", "cramped_room", "--stage", "rl"], 2, "'rl' is not one of bc, irl, ppo."),
    (["train", "--layout", "cramped_room", "--executor", "slurm"], 2, "'slurm' is not one of local, ray."),
    (["train", "--layout", "cramped_room", "--ppo-seed", "1", "--ppo-seed", "1"], 2, "PPO seeds are distinct"),
    (["train"], 2, "give either --layout NAME or --all"),
    (["study", "analyze", "--gg", "sometimes"], 2, "Invalid value for '--gg': 'sometimes' is not one of"),
    (["study", "analyze", "--alpha", "5"], 2, "strictly between 0 and 1"),
    (["study", "analyze", "--db", "sqlite:///no-such-study.db"], 2, "the study database 'no-such-study.db' does "
                                                                    "not exist."),
    (["study", "export", "--db", "sqlite:///no-such-study.db", "--out", "exported"], 2, "does not exist."),
    (["study", "simulate", "--favoured", "nosuch"], 2, "'nosuch' is not one of the study's agents (mesh, baseline)."),
    (["study", "simulate", "--mode", "solo"], 2, "'solo' is not one of human-agent, human-human, mixed."),
    (["study", "simulate", "--layout", "kitchen"], 2, "unknown layout 'kitchen'"),
    (["study", "plan", "--participants", "4", "--config", "no-such-study.toml"], 2, "Invalid value for '--config'"),
    (["ledger", "--file", "no-such-ledger.jsonl"], 2, "Invalid value for '--file'"),
]


@pytest.mark.parametrize("args, status, message", REFUSALS, ids=[" ".join(a) for a, _, _ in REFUSALS])
def test_a_bad_input_is_refused_in_one_line(args, status, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # relative file names that do not exist
    code, out, err = _run(args, capsys)
    assert code == status and out == "" and err.count("\n") == 1 and err.startswith("error: "), err
    assert message in err, err
    if status == 2:
        assert err.rstrip().endswith("--help' for help.")


def test_the_refusals_load_nothing_heavy(tmp_path):
    """Every refusal above in one fresh interpreter: none of them imports torch, numba, pandas, ..."""
    code = ("import sys\nfrom mesh.cli import main\n"
            "for words in [a.split('\\x1f') for a in sys.argv[1:]]:\n"
            "    try:\n        main(words)\n    except SystemExit as done:\n"
            "        assert done.code in (1, 2), (words, done.code)\n"
            "print(' '.join(sys.modules), file=sys.stderr)")
    done = subprocess.run([sys.executable, "-c", code, *("\x1f".join(a) for a, _, _ in REFUSALS)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    loaded = {m.split(".")[0] for m in done.stderr.split("\n")[-2].split()}
    assert not loaded & set(HEAVY), loaded & set(HEAVY)


def test_no_study_database_where_serve_stores_names_the_option(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MESH_CACHE", str(tmp_path))
    code, out, err = _run(["study", "analyze", "--out", str(tmp_path / "analysis")], capsys)
    assert code == 1 and out == "" and err == (f"error: no study database at {tmp_path}/study/study.db (where "
                                               "`mesh study serve` stores); give --db URL.\n")


@pytest.mark.parametrize("trial, message", [
    ("kitchen-train-1", "no trial 'kitchen-train-1'; ids look like cramped_room-train-1, cramped_room-train-3;"),
    ("cramped_room-train-2", "did you mean cramped_room-train-"),
])
def test_an_unknown_trial_id_is_refused_from_the_store_index(trial, message, store, capsys):
    code, out, err = _run(["data", "show", trial], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1 and message in err
    assert "`mesh data list` lists them all." in err


@pytest.mark.parametrize("name", ["mesh", "baseline", "strategy:1", "bc:0", "gt_br:1", "gt:test", "gt:cook1",
                                  "greedy", "greedy:0.15", "h_chef:cramped_room-test-2:0", "h_population"])
def test_agents_that_exist_pass(name):
    assert agent_problem(name, ["cramped_room"]) is None


def test_the_table_says_what_the_registry_says():
    from mesh.agents.registry import agent_forms, agent_layouts
    from mesh.experiments.hidden.family import HANDOVER, LAYOUTS, SIGNAL
    from mesh.layout_names import FIXED_AGENT_SEATS, HANDOVER_KITCHENS, SIGNAL_KITCHENS

    registered = agent_forms()
    assert set(registered) == set(AGENT_FORMS)
    # where the registry holds a form the table says the same (the hidden testbed registers none)
    assert {n: f for n, f in registered.items() if f is not None} == {
        n: AGENT_FORMS[n] for n, f in registered.items() if f is not None}
    assert {n: agent_layouts(n) for n in registered if agent_layouts(n)} == AGENT_LAYOUTS
    assert HIDDEN_KITCHENS == LAYOUTS
    assert (SIGNAL_KITCHENS, HANDOVER_KITCHENS) == (SIGNAL.layouts, HANDOVER.layouts)
    assert FIXED_AGENT_SEATS == {lay: HANDOVER.cook_seat for lay in HANDOVER.layouts}  # the study's fixed seat


def test_the_partner_styles_and_cook_modes_are_the_testbeds():
    from mesh.experiments.hidden.family import FAMILIES

    for fam in FAMILIES.values():
        assert {agent_problem(f"{fam.partner_tag}:{s.name}", list(fam.layouts)) for s in fam.styles_of()} == {None}
        assert {agent_problem(n, list(fam.layouts)) for n in fam.scripted} == {None}
        assert agent_problem(f"{fam.cook_tag}:oracle:40", list(fam.layouts)) is None


@pytest.mark.parametrize("name", ["signal:test", "signal-cook:adaptive", "signal-cook:matched:0", "signal-switch:train"])
def test_the_hidden_order_agents_pass_on_their_kitchens(name):
    signal = [lay for lay in HIDDEN_KITCHENS if lay.startswith("signal_")]
    assert agent_problem(name, signal) is None
    assert "plays only on signal_split" in agent_problem(name, ["cramped_room"])
    assert "(not handover_wall)" in agent_problem(name, ["handover_wall"])


@pytest.mark.parametrize("name", ["handover:test", "handover:top-taker-test0", "handover-cook:adaptive",
                                  "handover-cook:top", "handover-switch:bottom-taker-train3"])
def test_the_handover_agents_pass_on_their_kitchens(name):
    handover = [lay for lay in HIDDEN_KITCHENS if lay.startswith("handover_")]
    assert agent_problem(name, handover) is None
    assert "plays only on handover_wall, handover_tall, handover_wide, handover_corners (not signal_split)" in \
        agent_problem(name, ["signal_split"])


@pytest.mark.parametrize("name", ["hidden-adapt", "hidden_br:1", "hidden_generalist", "hidden-mesh-permuted"])
def test_the_trained_testbed_cooks_pass_on_both_families(name):
    assert agent_problem(name, list(HIDDEN_KITCHENS)) is None
    assert "plays only on signal_split" in agent_problem(name, ["cramped_room"])


def test_evaluate_all_plays_the_kitchens_of_a_name_that_has_its_own(capsys):
    # --all with the hidden testbed's agents checks them on their own kitchens (on the study layouts the
    # early check would say they play only on signal_split, ...): the bad partner is what it refuses
    code, out, err = _run(["evaluate", "--agent", "signal-cook:adaptive", "--partner", "signal:nosuch", "--all",
                           "--games", "1", "--json"], capsys)
    assert code == 2 and "unknown signalling partner 'nosuch'" in err and err.count("\n") == 1
    assert "plays only on" not in err


def test_the_registry_names_the_forms_of_an_unknown_agent():
    from mesh.agents.registry import UnknownAgentError, make_agent

    with pytest.raises(UnknownAgentError, match=r"the agents are baseline, .*bc:<k>, .*greedy\[:<epsilon>\], .*"
                                                r"h_chef:<trial_id>:<player>, .*strategy:<k>\."):
        make_agent("nosuch", None)


@pytest.mark.parametrize("library", [None, "DIR"])
def test_the_manifests_are_read_where_the_loaders_read(library, tmp_path):
    from mesh.policies.artifacts import library_roots

    lib = None if library is None else tmp_path
    assert [p.resolve() for p in _library_roots(lib)] == [p.resolve() for p in library_roots(lib)]


def test_the_population_manifest_lists_the_members():
    from mesh.policies.population import load_population

    manifest = json.loads((_library_roots(None)[-1] / "train" / "cramped_room" / "population.json").read_text())
    assert manifest["members"] == load_population("cramped_room").names


def test_seats_and_counts_read_as_the_engine_numbers_them(capsys):
    code, out, _ = _run(["strategies", "show", "cramped_room"], capsys)
    assert code == 0
    assert "  chef 0 does ≥" in out and "  chef 1 does ≥" in out and "player 0" not in out
    assert "Strategy 1: 1 team, " in out and " 1 teams" not in out


def test_a_training_seed_is_checked_only_where_it_chooses_a_policy(tmp_path, monkeypatch):
    from mesh.cli.options import train_seed_problem

    monkeypatch.setenv("MESH_CACHE", str(tmp_path))  # the shipped library alone

    assert train_seed_problem(["baseline", "h_proxy"], ["cramped_room"], (1, 2)) is None  # shipped seeds
    assert train_seed_problem(["greedy", "h_proxy"], ["cramped_room"], (9,)) is None  # no PPO policy played
    assert train_seed_problem(["handover-cook:top", "handover:test"], ["handover_wall"], (9,)) is None  # scripted
    hidden = train_seed_problem(["hidden_generalist"], ["signal_split"], (3,))  # the testbed's shipped cooks: 0, 1, 2
    assert "trained with seed 3" in hidden and "`mesh run hidden-train --out DIR --layout signal_split --seed 3`" in hidden
    assert "trained with seed 7" in train_seed_problem(["mesh", "h_proxy"], ["cramped_room"], (0, 7))


@pytest.mark.parametrize("command", [["study", "serve", "--port", "0"], ["study", "plan", "--participants", "4"],
                                     ["study", "simulate", "--participants", "1"]])
@pytest.mark.parametrize("toml, message", [
    ('agents = ["nosuch", "baseline"]\n', "study config, agents: unknown agent 'nosuch'; the agents are baseline,"),
    ('tutorial_agent = "stey"\n', "study config, tutorial_agent: unknown agent 'stey'"),
    ('layouts = ["cramped_room", "nowhere"]\n', "study config, layouts: unknown layout 'nowhere'; known layouts:"),
    ('layouts = ["lab.layout"]\n', "study config, layouts: layout file 'lab.layout' does not exist."),
])
def test_a_study_configs_bad_names_are_refused_from_its_toml(command, toml, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "study.toml").write_text(toml)
    db = [] if command[1] == "plan" else ["--db", f"sqlite:///{tmp_path}/s.db"]
    code, out, err = _run([*command, "--config", "study.toml", *db], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1 and message in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.toml"]  # no database made
