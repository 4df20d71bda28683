"""The hidden-order testbed's training plan and evaluation: equal total compute, the frozen test
split, paired comparisons, identification with κ, goals and the generated report."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from mesh.cli import main
from mesh.errors import MeshError
from mesh.evaluate import test_ledger
from mesh.experiments.hidden import evaluation as ev
from mesh.experiments.hidden import report
from mesh.experiments.hidden.family import SIGNAL
from mesh.experiments.hidden.train import BASE, BR, GENERALIST, HISTORY, _job
from mesh.policies import artifacts

LAYOUT = "signal_split"


def _cli(args: list[str], capsys) -> tuple[int, str]:
    """``mesh ARGS`` in this process: its exit status and what it wrote to stderr."""
    try:
        main(args)
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


@pytest.fixture
def base_library(tmp_path):
    """A library holding a stand-in ``hidden_base`` (the shipped cramped_room baseline's weights)."""
    dst = tmp_path / "train" / LAYOUT
    dst.mkdir(parents=True)
    shutil.copy(artifacts.pretrained_root() / "train" / "cramped_room" / "baseline.pt", dst / f"{BASE}.pt")
    return tmp_path


@pytest.mark.parametrize("steps", [2_000_000, 300_000])
def test_each_control_has_as_many_steps_as_the_adaptive_cook_holds_in_all(base_library, steps):
    held = [_job(LAYOUT, n, steps, 0, root=base_library) for n in (BASE, BR.format(c=0), BR.format(c=1))]
    for control in (GENERALIST, HISTORY):
        job = _job(LAYOUT, control, steps, 0, root=base_library)
        assert job.config.total_steps == sum(j.config.total_steps for j in held)
    assert held[1].init_policy is not None and held[1].config.init_actor == "bc"  # fine-tuned from the base
    scratch = [_job(LAYOUT, BR.format(c=c), steps, 0, recipe="scratch") for c in (0, 1)]
    assert _job(LAYOUT, GENERALIST, steps, 0).config.total_steps == sum(j.config.total_steps for j in scratch)
    assert all(j.init_policy is None for j in scratch)


def test_a_response_needs_its_base_and_says_how_to_train_it(tmp_path):
    with pytest.raises(MeshError, match="train hidden_base first"):
        _job(LAYOUT, BR.format(c=0), 1000, 1, root=tmp_path)


def test_responses_train_with_their_class_only(base_library):
    for c in (0, 1):
        job = _job(LAYOUT, BR.format(c=c), 1000, 0, root=base_library)
        assert {s.label for s in job.partner.population.styles} == {c}
    assert {s.label for s in _job(LAYOUT, GENERALIST, 1000, 0).partner.population.styles} == {0, 1}


def test_the_test_split_must_be_frozen_before_it_is_evaluated(tmp_path, monkeypatch, capsys):
    ledger = tmp_path / "ledger.jsonl"
    monkeypatch.setenv(test_ledger.ENV, str(ledger))
    assert not ev.frozen(test_ledger.read(ledger))
    with pytest.raises(MeshError, match="not frozen"):
        ev.main(ev.Config(layout=[LAYOUT]))
    code, err = _cli(["run", "hidden-eval", "--layout", LAYOUT], capsys)
    assert code == 1 and err.count("\n") == 1 and "not frozen" in err
    assert _cli(["run", "hidden-eval", "--freeze"], capsys)[0] == 0
    lines = test_ledger.read(ledger)
    assert ev.frozen(lines) and lines[-1]["frozen"]["styles"] == [s.name for s in SIGNAL.styles_of("test")]
    assert len(lines[-1]["frozen"]["styles"]) >= 10
    assert not ev.frozen([{**lines[-1], "frozen": {"sha256": "0" * 64}}])  # another draw is not this one


@pytest.mark.parametrize("args", [["--layout", "cramped_room"], ["--split", "train"], ["--games", "0"],
                                  ["--from-json", "no/such.json"]])
def test_bad_options_are_one_sentence_with_status_2(args, capsys):
    code, err = _cli(["run", "hidden-eval", *args], capsys)
    assert code == 2 and err.startswith("error:") and err.count("\n") == 1


def _cell(soups, labels, partners, chosen=None):
    return {"soups": list(soups), "wrong": [1] * len(soups), "labels": list(labels), "partners": list(partners),
            "chosen": chosen or {}}


def test_compare_pairs_games_by_seed_and_partner():
    partners = ["a", "a", "b", "b"] * 2  # two seeds, two partners, two games each
    a = _cell([3, 5, 1, 1, 4, 4, 2, 2], [0] * 8, partners)
    b = _cell([1, 1, 1, 1, 1, 1, 1, 1], [0] * 8, partners)
    out = ev.compare(a, b, seeds=2)
    assert out["units"] == 4 and out["diff"] == pytest.approx(np.mean([3, 0, 3, 1]))
    assert 0 < out["p"] < 1


def test_matched_and_wrong_take_the_response_of_each_games_class():
    labels, partners = [0, 1, 0, 1], ["x", "y", "x", "y"]
    cells = {"hidden_br:0": _cell([6, 1, 5, 2], labels, partners), "hidden_br:1": _cell([0, 7, 1, 8], labels, partners)}
    matched, wrong = ev.matched_wrong(cells)
    assert matched["soups"] == [6, 7, 5, 8] and wrong["soups"] == [0, 1, 1, 2]


def test_identification_counts_the_new_class_after_a_switch():
    labels = [0, 0, 1, 1]
    cell = _cell([0] * 4, labels, ["p"] * 4, {"100": [0, 0, 1, 1], "400": [1, 1, 0, 1]})
    plain = ev.identification(cell)
    assert plain["100"] == {"accuracy": 1.0, "kappa": 1.0} and plain["400"]["accuracy"] == 0.25
    switched = ev.identification(cell, switch=True)
    assert switched["100"]["accuracy"] == 1.0 and switched["400"]["accuracy"] == 0.75
    guessing = ev.identification(_cell([0] * 4, labels, ["p"] * 4, {"25": [-1, -1, -1, -1]}))
    assert guessing["25"] == {"accuracy": 0.5, "kappa": 0.0}  # a cook that still guesses is a coin


def _synthetic_results(gain: float) -> dict:
    """A kitchen's results with known soups: matched 6, wrong 1, generalists 3, oracle 3 + gain."""
    rng = np.random.default_rng(0)
    partners = [f"p{j}" for j in range(10) for _ in range(4)]
    labels = [j % 2 for j in range(10) for _ in range(4)]

    def cell(mean, chosen=None):
        return _cell((mean + rng.normal(0, 0.3, 40)).round(1).tolist(), labels, partners, chosen)

    truth = {str(t): labels for t in (25, 50, 100, 200, 400)}
    cells = {"hidden_br:0": cell(0), "hidden_br:1": cell(0), GENERALIST: cell(3), HISTORY: cell(2.5),
             "hidden-adapt": cell(3 + gain, truth), "hidden-permuted": cell(1), "hidden-mesh": cell(3 + 0.8 * gain, truth),
             "hidden-mesh-permuted": cell(1), **{f"oracle@{t}": cell(3 + gain * (1 - t / 400)) for t in ev.REVEALS},
             **{s: cell(4) for s in ev.SCRIPTED}, **{f"switch:{n}": cell(2, truth) for n in ev.SWITCHED},
             "signal-cook:adaptive": cell(5, truth)}
    idx = np.arange(40)
    s0, s1 = np.where(np.asarray(labels) == 0, 6.0, 1.0), np.where(np.asarray(labels) == 1, 6.0, 1.0)
    cells["hidden_br:0"]["soups"], cells["hidden_br:1"]["soups"] = (s0 + 0.01 * idx).tolist(), (s1 + 0.01 * idx).tolist()
    cells["matched"], cells["wrong"] = ev.matched_wrong(cells)
    res = {"layout": LAYOUT, "split": "test", "games": 4, "seeds": [0], "best_single": ev.best_single(cells), "cells": cells,
           "identification": {n: ev.identification(cells[n]) for n in ev.BELIEF_AGENTS},
           "step_ms": dict.fromkeys(ev.COST_AGENTS, 0.5),
           "recipe": "finetune", "ppo_steps": {BASE: 2, "hidden_br_0": 1, "hidden_br_1": 1, GENERALIST: 4, HISTORY: 4},
           "recognition": {"ari": 1.0, "n_hidden": 2, "k": 2, "responses": ["hidden_br_0", "hidden_br_1"],
                           "cluster_classes": [0, 1]}}
    res["identification"].update({f"switch:{n}": ev.identification(cells[f"switch:{n}"], True) for n in ("hidden-adapt", "hidden-mesh")})
    res["comparisons"] = [{"layout": LAYOUT, "a": a, "b": res["best_single"] if b == "best" else b,
                           **ev.compare(cells[a], cells[res["best_single"] if b == "best" else b], 1)}
                          for a, b in ev.COMPARISONS]
    return res


def test_goals_read_the_numbers_and_the_report_states_them():
    good, flat = _synthetic_results(3.0), _synthetic_results(0.0)
    flat["layout"] = "signal_ring"
    for row in flat["comparisons"]:
        row["layout"] = "signal_ring"
    ev.holm_all([good, flat])
    g, f = good["goals"], flat["goals"]
    assert g["wrong_cost"]["holds"] and g["wrong_cost"]["value"] == pytest.approx(5.0, abs=0.1)
    assert g["oracle_over_best"]["holds"] and not f["oracle_over_best"]["holds"]
    assert g["mesh_share_of_oracle"]["value"] == pytest.approx(0.8, abs=0.1) and g["mesh_share_of_oracle"]["holds"]
    assert g["reveal_curve_falls"]["holds"] and g["mesh_identified_quarter"]["holds"]
    assert g["generalist_recovers"]["value"] == pytest.approx(0.4, abs=0.05)
    out = {"command": "mesh run hidden-eval", "split": "test", "results": [good, flat]}
    text = "\n".join(report.lines(json.loads(json.dumps(out, default=float))))
    assert "| oracle@0 − best single ≥ max(1.5, 20 %), Holm-significant | ✓ +3.0" in text and "| ✗ +0.0" in text
    assert "`signal_split`: the wrong response costs 5.0" in text
    assert "matched − wrong is +5.0" in text  # the findings read the smaller gap of the two kitchens first
    assert "| oracle@0 | best | " in text and " 1 / 0 of 2 |" in text  # the oracle wins in one kitchen after Holm


def test_the_figure_is_written(tmp_path):
    res = _synthetic_results(2.0)
    ev.holm_all([res])
    path = report.figure({"results": [res]}, tmp_path / "reveal.png")
    assert path.stat().st_size > 1000


class _Twin(ev.BeliefCook.__mro__[1]):  # an Agent: plays `cook`, asks `ref` the same question every step
    def __init__(self, cook, ref):
        super().__init__(0)
        self.cook, self.ref, self.gaps = cook, ref, []

    def reset(self, layout, index, n=None):
        super().reset(layout, index, n)
        self.cook.reset(layout, index, n)
        self.ref.reset(layout, index, n)

    def act(self, state, obs):
        self.gaps.append(float(np.abs(self.cook.action_probs(state, obs) - self.ref.action_probs(state, obs)).max()))
        self.ref._state = state
        return self.cook.act(state, obs)

    def observe(self, joint, result):
        self.cook.observe(joint, result)
        self.ref.observe(joint, result)


def test_an_adaptive_cook_told_the_class_acts_as_that_response_with_its_history_window():
    from mesh.env.features import N_FEATURES
    from mesh.env.layout import load_layout
    from mesh.experiments.hidden.agents import partner
    from mesh.experiments.hidden.history import window
    from mesh.learn.history import HistoryAgent
    from mesh.policies.ppo import PPOPolicy
    from mesh.rollouts.play import play

    lay = load_layout(LAYOUT)
    rng = np.random.default_rng(0)
    width = N_FEATURES + window(LAYOUT).n_features

    def policy():
        return PPOPolicy([rng.normal(0, 0.3, (16, width)), rng.normal(0, 0.3, (6, 16))],  # (out, in), as torch keeps them
                         [np.zeros(16), np.zeros(6)], "relu", {}, None)

    experts = [policy(), policy()]
    mate = partner("left-tomato-test0", lay, seed=1)  # every game class 1: the oracle plays experts[1]
    cook = ev.BeliefCook(experts, "oracle", reveal_at=0)
    cook.partner = mate
    twin = _Twin(cook, HistoryAgent(experts[1], window(LAYOUT)))
    roll = play(twin, mate, lay, 4, seed=0, agent_index=1 - lay.order_seer, horizon=200)
    assert roll.actions.shape[0] == 200 and max(twin.gaps) < 1e-6
    assert cook.memory is not None and (cook.memory.tokens >= 0).any()  # the window was filled


def test_training_reports_its_progress_on_stderr_each_tenth(capsys):
    from mesh.experiments.hidden.train import _progress

    report = _progress("signal_split seed 0: hidden_br_0, hidden_br_1", 1000)
    for steps in range(0, 1001, 50):
        report(0, {"env_steps": steps, "soups_mean": steps / 500})
        report(1, {"env_steps": steps})  # one line per batch: the first policy's curve
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 10 and lines[-1].endswith("100% of 1,000 steps, soups 2.00")
