"""The testbed's handover family: a partner keeps its convention (onions from its own handover counter
into a pot, the other counter's cleared away), nothing on the board tells the classes apart, the
label-given belief names and follows the class, the history tokens, recognition from team games,
training with the cook's seat fixed and equal compute, and bad names refused in one sentence (on the
command line: one line, status 2, before anything is played)."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from dataclasses import asdict
from types import SimpleNamespace

import numpy as np
import pytest

from mesh.cli import main
from mesh.cli.options import HANDOVER_KITCHENS, agent_layouts, agent_problem
from mesh.env.events import EV_PICKUP_ONION_COUNTER, EV_PLACE_ONION_COUNTER, EV_POT_ONION
from mesh.env.layout import load_layout
from mesh.errors import MeshError
from mesh.evaluate import test_ledger
from mesh.experiments.hidden.agents import partner
from mesh.experiments.hidden.evaluation import recipe_of
from mesh.experiments.hidden.family import HANDOVER, family, family_of
from mesh.experiments.hidden.handover.belief import OTHER, HandoverBelief, HandoverTracker
from mesh.experiments.hidden.handover.cooks import HandoverCook
from mesh.experiments.hidden.handover.data import SYMBOLS, team_games
from mesh.experiments.hidden.handover.history import TOKENS, window
from mesh.experiments.hidden.handover.kitchens import COOK, LAYOUTS, PARTNER, kitchen
from mesh.experiments.hidden.handover.partners import CLASSES, HandoverPartner, Style, draw_styles, styles_of
from mesh.experiments.hidden.models import response_names
from mesh.experiments.hidden.recognise import recognise
from mesh.experiments.hidden.train import BASE, BR, GENERALIST, HISTORY, _job, recipe_for
from mesh.learn.games import TrainingGames
from mesh.learn.shaping import RewardConfig, TrainingReward
from mesh.policies import artifacts
from mesh.rollouts.play import play

LAYOUT = "handover_wall"


def _exact(label: int, react: int = 1, patience: int = 2) -> Style:
    """A partner of class ``label`` that never idles or acts at random."""
    return Style(name=f"exact-{label}", label=label, split="test", react=react, patience=patience, dish_early=True,
                 idle=0.0, epsilon=0.0)


def _watched(cook: HandoverCook, mate: HandoverPartner, layout: str = LAYOUT, n: int = 4, horizon: int = 300):
    """``n`` games of ``cook`` (chef 0) with ``mate``; every onion the partner took off a counter and
    put down again, as ``(game, cell taken from, event code, cell put into)``, and the tracker's view."""
    k = kitchen(layout)
    tracker = HandoverTracker(k)
    tracker.reset(n)
    taken: dict[int, int] = {}
    moves, settled = [], []

    def on_step(t, state, res, orders):
        if res is None:
            return
        code, cell = res.events.code[:, PARTNER], res.events.cell[:, PARTNER]
        for g in range(n):
            if code[g] == EV_PICKUP_ONION_COUNTER:
                taken[g] = int(cell[g])
            elif code[g] in (EV_POT_ONION, EV_PLACE_ONION_COUNTER) and g in taken:
                moves.append((g, taken.pop(g), int(code[g]), int(cell[g])))
        settled.extend(tracker.update(state, res))

    roll = play(cook, mate, load_layout(layout), n, seed=0, agent_index=COOK, horizon=horizon, on_step=on_step)
    return roll, moves, settled


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("label", [0, 1])
def test_a_partner_keeps_its_convention(layout, label):
    k = kitchen(layout)
    own, other = k.handover[label], k.handover[1 - label]
    roll, moves, settled = _watched(HandoverCook(f"matched:{label}", seed=0), HandoverPartner([_exact(label)], seed=1),
                                    layout)
    assert moves and all(src == own and code == EV_POT_ONION and dst in k.pots for _, src, code, dst in moves)
    assert settled and all(c == label and used for _, c, used in settled)  # the tracker: every one used
    assert (roll.soups >= 3).all()
    roll, moves, settled = _watched(HandoverCook(f"matched:{1 - label}", seed=0),
                                    HandoverPartner([_exact(label)], seed=1), layout)
    assert moves and all(src == other and code == EV_PLACE_ONION_COUNTER and dst in k.discard
                         for _, src, code, dst in moves)  # cleared onto its own counters, never into a pot
    assert settled and all(c == 1 - label and not used for _, c, used in settled)
    assert roll.soups.sum() == 0
    per_game = Counter(g for g, *_ in moves)  # once its own counters are full it leaves them lying
    assert max(per_game.values()) <= len(k.discard)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_the_kitchens_are_mirror_images_top_to_bottom(layout):
    lay, k = load_layout(layout), kitchen(layout)
    rows = [r.replace("1", " ").replace("2", " ") for r in lay.grid]
    assert rows == rows[::-1]
    axis = (lay.height - 1) // 2
    assert lay.height % 2 == 1 and all(lay.xy(c)[1] == axis for c in lay.start_cells)

    def mirror(c: int) -> int:
        x, y = lay.xy(c)
        return lay.cell(x, lay.height - 1 - y)

    top, bottom = k.handover
    assert mirror(top) == bottom and lay.xy(top)[1] < axis
    for cells in (k.divider, k.discard, k.pots, k.dishes, k.serves):
        assert {mirror(c) for c in cells} == set(cells)
    assert set(k.handover) <= set(k.divider) and not set(k.divider) & set(k.discard)


def test_the_classes_styles_differ_only_in_their_convention():
    styles = draw_styles()
    by_class = [[s for s in styles if s.label == c] for c in range(len(CLASSES))]
    assert len(by_class[0]) == len(by_class[1]) > 0
    for a, b in zip(*by_class, strict=True):
        da, db = asdict(a), asdict(b)
        assert da.pop("name").removeprefix(CLASSES[0]) == db.pop("name").removeprefix(CLASSES[1])
        assert da.pop("label") == 0 and db.pop("label") == 1 and da == db
    names = {split: {s.name for s in styles_of(split)} for split in ("train", "validation", "test")}
    assert not (names["train"] & names["test"]) and not (names["validation"] & names["test"])
    assert all({s.label for s in styles_of(split)} == {0, 1} for split in names)


def test_pooled_over_classes_a_fixed_counter_is_right_about_half_the_time():
    styles = styles_of("test")
    mate = HandoverPartner(styles, seed=1, games_per_member=2)
    roll, _, settled = _watched(HandoverCook("top", seed=0), mate, n=2 * len(styles))
    labels = np.asarray(mate.population.labels)[mate.game_members]
    served = roll.soups > 0
    assert 0.35 < served.mean() < 0.65
    assert served[labels == 0].all() and roll.soups[labels == 1].sum() <= 1  # a random move may pot one
    top = [used for _, c, used in settled if c == 0]
    assert top and 0.2 < np.mean(top) < 0.8  # the same onion on the same counter: used or cleared by class


@pytest.mark.parametrize("label", [0, 1])
def test_the_belief_names_the_class_after_the_first_settled_onion(label):
    cook = HandoverCook("coin", seed=0)
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    play(cook, HandoverPartner([_exact(label)], seed=1), load_layout(LAYOUT), 4, seed=0, horizon=120,
         on_step=lambda t, s, r, o: r is not None and seen.append((cook.belief.evidence.copy(), cook.beliefs().copy())))
    evidence, probs = np.array([e for e, _ in seen]), np.array([p for _, p in seen])
    assert (evidence[0] == 0).all() and np.allclose(probs[0], 0.5)
    for g in range(4):
        first = int(np.argmax(evidence[:, g] > 0))
        assert first > 0 and evidence[first, g] == 1 and np.allclose(probs[first - 1, g], 0.5)
        assert probs[first, g, label] == pytest.approx(0.95)  # one onion, used or cleared, names the class
        assert (probs[first:, g, label] >= 0.95 - 1e-9).all()
    for mode, want in (("adaptive", label), ("permuted", 1 - label)):
        mate = HandoverPartner([_exact(label)], seed=1)
        other = HandoverCook(mode, seed=0)
        choices: list[np.ndarray] = []
        play(other, mate, load_layout(LAYOUT), 4, seed=0, horizon=120,
             on_step=lambda t, s, r, o, seen=choices, cook=other: seen.append(cook.choice().copy()))
        assert (choices[0] == -1).all() and (choices[-1] == want).all()  # a coin until an onion settles


def _result(code: int, cell: int, n: int = 1) -> SimpleNamespace:
    """A step's result in which the partner of every game did ``code`` at ``cell`` (the cook nothing)."""
    codes, cells = np.zeros((n, 2), np.int8), np.zeros((n, 2), np.int64)
    codes[:, PARTNER], cells[:, PARTNER] = code, cell
    return SimpleNamespace(events=SimpleNamespace(code=codes, cell=cells))


def test_each_outcome_at_a_handover_counter_is_evidence_and_the_middle_none():
    k = kitchen(LAYOUT)
    b = HandoverBelief(k, noise=0.1)
    b.reset(1)
    assert np.allclose(b.probs(), 0.5)
    middle = next(c for c in k.divider if c not in k.handover)
    assert b.update(None, _result(EV_PICKUP_ONION_COUNTER, middle)) == []
    assert b.update(None, _result(EV_POT_ONION, k.pots[0])) == [(0, OTHER, True)]
    assert b.evidence[0] == 0 and np.allclose(b.probs(), 0.5)
    b.update(None, _result(EV_PICKUP_ONION_COUNTER, k.handover[0]))
    assert b.update(None, _result(EV_PLACE_ONION_COUNTER, k.discard[0])) == [(0, 0, False)]  # top cleared: class 1
    assert b.evidence[0] == 1 and b.probs()[0, 1] == pytest.approx(0.9)
    b.update(None, _result(EV_PICKUP_ONION_COUNTER, k.handover[1]))
    b.update(None, _result(EV_POT_ONION, k.pots[1]))  # bottom used: class 1 again
    assert b.probs()[0, 1] == pytest.approx(0.81 / 0.82)
    assert b.update(None, _result(EV_POT_ONION, k.pots[1])) == []  # an onion not taken off the divider
    b.update(None, _result(EV_PICKUP_ONION_COUNTER, k.discard[0]))  # nor one taken back from its own counter
    assert b.update(None, _result(EV_POT_ONION, k.pots[0])) == [] and b.evidence[0] == 2


@pytest.mark.parametrize("label", [0, 1])
def test_the_belief_follows_a_partner_that_switches(label):
    cook = HandoverCook("adaptive", seed=0)
    mate = HandoverPartner([_exact(label)], seed=1, switch_at=100)
    probs: list[np.ndarray] = []
    play(cook, mate, load_layout(LAYOUT), 4, seed=0, horizon=400,
         on_step=lambda t, s, r, o: r is not None and probs.append(cook.beliefs()[:, label].copy()))
    p = np.array(probs)
    assert (p[99] > 0.99).all() and (p[-1] < 0.01).all()  # sure of the first class, then of the new one
    assert (mate.game_labels == 1 - label).all() and (cook.choice() == 1 - label).all()
    assert all(mate.own_counter(g) == kitchen(LAYOUT).handover[1 - label] for g in range(4))


def _tokens_played(cook: HandoverCook, mate: HandoverPartner, n: int = 4, horizon: int = 300, reset_when=None):
    """Games with a history window filled alongside; per step the window's newest tokens and the events."""
    w = window(LAYOUT)
    w.reset(n)
    rows = []

    def on_step(t, state, res, orders):
        if res is None:
            return
        if reset_when is not None:
            reset_when(w, rows)
        before = w.tokens.copy()
        w.update(state, None, res)
        pushed = np.where((w.tokens != before).any(axis=1), w.tokens[:, 0], -1)
        rows.append((pushed, res.events.code.copy(), res.events.cell.copy()))

    play(cook, mate, load_layout(LAYOUT), n, seed=0, agent_index=COOK, horizon=horizon, on_step=on_step)
    return w, rows


@pytest.mark.parametrize(("c", "label"), [(0, 0), (0, 1), (1, 1), (1, 0)])
def test_history_tokens_name_the_counter_and_the_outcome(c, label):
    k = kitchen(LAYOUT)
    w, rows = _tokens_played(HandoverCook(f"matched:{c}", seed=0), HandoverPartner([_exact(label)], seed=1))
    kinds = Counter(TOKENS[t] for pushed, _, _ in rows for t in pushed if t >= 0)
    side = ("top", "bottom")[c]
    outcome = "used" if c == label else "cleared"
    assert set(kinds) == {f"placed_{side}", f"{outcome}_{side}"}
    placed = sum(int(((code[:, COOK] == EV_PLACE_ONION_COUNTER) & (cell[:, COOK] == k.handover[c])).sum())
                 for _, code, cell in rows)
    settled = sum(int(((code[:, PARTNER] == (EV_POT_ONION if c == label else EV_PLACE_ONION_COUNTER))).sum())
                  for _, code, _ in rows)
    both = sum(int(((t >= 2)[:, None] & (code[:, COOK] == EV_PLACE_ONION_COUNTER)[:, None]).sum())
               for t, code, _ in rows)  # a step with both gives the partner's token only
    assert kinds[f"{outcome}_{side}"] == settled > 0 and kinds[f"placed_{side}"] == placed - both
    assert w.features().shape == (4, w.n_features) and w.features().sum(axis=1).max() == w.window


def test_history_tokens_start_afresh_each_episode():
    """An onion the partner holds when the episode ends is no one's in the next (EventWindow.reset
    resets the tokenizer's tracker)."""
    held: dict[int, int] = {}

    def reset_when(w, rows):
        if not held and (w.tokenize.tracker.taken >= 0).any():
            g = int(np.flatnonzero(w.tokenize.tracker.taken >= 0)[0])
            held[g] = len(rows)
            w.reset(w.tokens.shape[0])
            assert (w.tokens == -1).all() and (w.tokenize.tracker.taken == -1).all()

    w, rows = _tokens_played(HandoverCook("matched:0", seed=0), HandoverPartner([_exact(0)], seed=1),
                             reset_when=reset_when)
    (g, at), = held.items()
    later = [(pushed[g], code[g, PARTNER]) for pushed, code, _ in rows[at:]]
    first_pot = next(i for i, (_, code) in enumerate(later) if code == EV_POT_ONION)
    assert later[first_pot][0] not in (2, 3)  # the onion taken before the reset is not counted as used
    assert any(t == 2 for t, _ in later[first_pot + 1:])  # later ones are


def test_recognition_recovers_the_classes_from_team_games():
    games = team_games(LAYOUT, "train", games_per_partner=2, seed=0)
    styles = styles_of("train")
    assert len(games.partners) == 2 * len(styles) and games.obs.shape[0] == games.actions.shape[0] == len(games.game)
    rec = recognise(games)
    assert rec.ari >= 0.9 and rec.k == len(CLASSES) and rec.left_out == 0
    by_class = {c: {rec.partner_cluster[s.name] for s in styles if s.label == c} for c in (0, 1)}
    assert all(len(v) == 1 for v in by_class.values()) and by_class[0] != by_class[1]
    # each found strategy is one class's training partners: its cook is that class's response
    cluster = {c: next(iter(v)) for c, v in by_class.items()}
    assert response_names(rec) == [BR.format(c=c) for c in sorted(cluster, key=cluster.get)]
    for label, seq in zip(games.labels, games.soups, strict=True):  # a coin cook: each partner uses and clears
        kinds = Counter(SYMBOLS[s] for s in seq)
        own, other = ("top", "bottom")[label], ("bottom", "top")[label]
        assert kinds[f"{own}-used"] > 0 and kinds[f"{other}-cleared"] > 0
        assert kinds[f"{own}-cleared"] + kinds[f"{other}-used"] <= 2  # only by a random move


def test_the_training_games_keep_the_learner_on_the_cook_seat():
    mate = HandoverPartner(styles_of("train"), seed=1)
    reward = TrainingReward(RewardConfig(kind="baseline", shaping_horizon=100.0, shaping_mode="shared"))
    games = TrainingGames(LAYOUT, mate, reward, n_envs=8, horizon=3, seed=0, seat=0)
    for _ in range(7):  # across two restarts
        assert (games.learner == 0).all() and (mate.index == 1).all()
        obs, rew, done = games.step(np.zeros(8, np.int64))
        assert obs.shape == (8, games.n_obs)
    drawn = TrainingGames(LAYOUT, HandoverPartner(styles_of("train"), seed=1), reward, n_envs=64, horizon=3, seed=0)
    assert drawn.seat is None and 0 < drawn.learner.mean() < 1  # without a seat: drawn per game
    signal = TrainingGames("signal_split", partner("train", load_layout("signal_split")), reward, n_envs=4, horizon=3)
    assert (signal.learner == 1 - signal.layout.order_seer).all()
    with pytest.raises(ValueError, match="seat must be 0, 1 or None"):
        TrainingGames(LAYOUT, mate, reward, n_envs=2, seat=2)


@pytest.fixture
def base_library(tmp_path):
    """A library holding a stand-in ``hidden_base`` for the handover and the signal kitchen."""
    for layout in (LAYOUT, "signal_split"):
        dst = tmp_path / "train" / layout
        dst.mkdir(parents=True)
        shutil.copy(artifacts.pretrained_root() / "train" / "cramped_room" / "baseline.pt", dst / f"{BASE}.pt")
    return tmp_path


def test_training_on_a_handover_kitchen_fixes_the_cook_seat_and_shares_the_shaping(base_library):
    for name in (BASE, GENERALIST, HISTORY):
        job = _job(LAYOUT, name, 1000, 0, root=base_library)
        assert job.seat == HANDOVER.cook_seat == 0 and job.config.reward.shaping_mode == "shared"
        assert job.partner.name.startswith("handover:train") and isinstance(job.partner, HandoverPartner)
    for c in (0, 1):
        scratch = _job(LAYOUT, BR.format(c=c), 1000, 0, recipe="scratch")
        assert scratch.seat == 0 and scratch.config.reward.shaping_mode == "shared"
        assert {s.label for s in scratch.partner.population.styles} == {c}
        tuned = _job(LAYOUT, BR.format(c=c), 1000, 0, root=base_library)
        assert tuned.seat == 0 and tuned.config.reward.shaping_horizon == 0  # the fine-tune pays no shaping
    assert _job(LAYOUT, HISTORY, 1000, 0).memory.n_features == len(TOKENS) * HANDOVER.window_size
    for name in (BASE, GENERALIST, BR.format(c=0)):  # the signal family's seats follow its orders
        job = _job("signal_split", name, 1000, 0, root=base_library)
        assert job.seat is None and job.config.reward.shaping_mode == "own"


def test_the_shaped_recipe_pays_a_handover_cook_the_teams_shaping(base_library):
    """The cook never touches a pot: its own shaping would be 0 all along (the signal cook keeps its own)."""
    job = _job(LAYOUT, BR.format(c=0), 1000, 0, recipe="shaped", root=base_library)
    assert job.config.reward.shaping_horizon == 500 and job.config.reward.shaping_mode == "shared"
    assert job.init_policy is not None and job.seat == 0
    signal = _job("signal_split", BR.format(c=0), 1000, 0, recipe="shaped", root=base_library)
    assert signal.config.reward.shaping_horizon == 500 and signal.config.reward.shaping_mode == "own"


@pytest.mark.parametrize("steps", [2_000_000, 300_000])
def test_each_generalist_has_as_many_steps_as_the_responses_and_base(base_library, steps):
    held = [_job(LAYOUT, n, steps, 0, root=base_library) for n in (BASE, BR.format(c=0), BR.format(c=1))]
    scratch = [_job(LAYOUT, BR.format(c=c), steps, 0, recipe="scratch") for c in (0, 1)]
    for control in (GENERALIST, HISTORY):
        job = _job(LAYOUT, control, steps, 0, root=base_library)
        assert job.config.total_steps == sum(j.config.total_steps for j in held)
        assert job.config.total_steps == sum(j.config.total_steps for j in scratch)
    assert held[1].init_policy is not None and held[1].config.init_actor == "bc"  # fine-tuned from the base
    assert {s.label for s in _job(LAYOUT, GENERALIST, steps, 0).partner.population.styles} == {0, 1}


def _one_sentence(exc: pytest.ExceptionInfo) -> None:
    text = str(exc.value)
    assert isinstance(exc.value, MeshError) and "\n" not in text and text.endswith(".") and text.count(". ") == 0


def test_bad_names_are_one_sentence():
    with pytest.raises(MeshError, match="unknown handover kitchen 'cramped_room'") as exc:
        kitchen("cramped_room")
    _one_sentence(exc)
    with pytest.raises(MeshError, match="unknown handover partner 'nobody'") as exc:
        partner("nobody", load_layout(LAYOUT))
    _one_sentence(exc)
    for mode in ("sideways", "matched:2", "matched:x", "oracle:", "oracle:soon", "top:1", "adaptive:1"):
        with pytest.raises(MeshError, match=f"unknown cook '{mode}'") as exc:
            HandoverCook(mode)
        _one_sentence(exc)
    with pytest.raises(MeshError, match="unknown testbed kitchen 'cramped_room'") as exc:
        family_of("cramped_room")
    _one_sentence(exc)
    with pytest.raises(MeshError, match="unknown testbed family 'relay'"):
        family("relay")
    assert family_of(LAYOUT) is HANDOVER and HandoverCook("oracle:25").reveal_at == 25



def _cli(args: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as stop:
        main(args)
    out, err = capsys.readouterr()
    return stop.value.code, out, err


REFUSALS = [  # (arguments, what the one line says); every one a usage error (status 2)
    (["run", "hidden-train", "--out", "lib", "--family", "relay"], "unknown testbed family 'relay'; known: signal, "
                                                                   "handover."),
    (["run", "hidden-train", "--out", "lib", "--layout", "handover_hall"], "unknown testbed kitchen 'handover_hall'"),
    (["run", "hidden-eval", "--family", "relay"], "unknown testbed family 'relay'"),
    (["run", "hidden-eval", "--family", "handover", "--layout", "signal_split"],
     "kitchen 'signal_split' is of the signal family; pass --family signal."),
    (["evaluate", "--agent", "handover-cook:adaptive", "--partner", "handover:nobody", "--layout", LAYOUT],
     "unknown handover partner 'nobody'; name a split (train, validation, test) or a style"),
    (["evaluate", "--agent", "handover-cook:sideways", "--partner", "handover:test", "--layout", LAYOUT],
     "unknown cook mode 'sideways'; the modes are matched:0, matched:1, top, bottom, coin, adaptive, permuted,"),
    (["evaluate", "--agent", "handover-cook:coin", "--partner", "handover:test", "--layout", "cramped_room"],
     "agent 'handover-cook' plays only on handover_wall, handover_tall, handover_wide, handover_corners "
     "(not cramped_room)"),
    (["evaluate", "--agent", "signal-cook:coin", "--partner", "handover:test", "--layout", LAYOUT],
     f"agent 'signal-cook' plays only on signal_split, signal_corridor, signal_ring, signal_room (not {LAYOUT})"),
    (["evaluate", "--agent", "handover-cook:coin", "--partner", "handover:test", "--layout", LAYOUT, "--agent-index", "1"],
     f"on {LAYOUT} the agent plays chef 0 only."),
    (["evaluate", "--agent", "baseline", "--partner", "handover:test", "--layout", LAYOUT],
     f"agent 'baseline' does not play on the handover kitchen {LAYOUT}; there the agents are "
     "handover:<split|style>, handover-cook:<mode>, handover-switch:<split|style>, hidden-adapt,"),
]


@pytest.mark.parametrize("args, message", REFUSALS, ids=[" ".join(a) for a, _ in REFUSALS])
def test_bad_names_on_the_command_line_are_one_line_with_status_2(args, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _cli(args, capsys)
    assert code == 2 and out == "" and err.count("\n") == 1 and err.startswith("error: "), err
    assert message in err, err
    assert list(tmp_path.iterdir()) == []  # nothing trained, played or written


def test_the_command_lines_table_knows_the_handover_agents(capsys, tmp_path, monkeypatch):
    assert HANDOVER_KITCHENS == LAYOUTS and agent_layouts(["handover-cook:adaptive"]) == LAYOUTS
    for name in ("handover:test", "handover:bottom-taker-train3", "handover-switch:validation", "handover-cook:top",
                 "handover-cook:matched:1", "handover-cook:oracle:50", "hidden_br:1", "hidden-adapt"):
        assert agent_problem(name, list(LAYOUTS)) is None, name
    assert test_ledger.test_split_names(["handover:test", "handover-switch:top-taker-test2", "handover:train",
                             "handover:bottom-taker-validation1"]) == ["handover:test", "handover-switch:top-taker-test2"]
    ledger = tmp_path / "ledger.jsonl"
    monkeypatch.setenv(test_ledger.ENV, str(ledger))
    code, out, err = _cli(["evaluate", "--agent", "handover-cook:matched:0", "--partner", "handover:top-taker-test0",
                           "--layout", LAYOUT, "--games", "1", "--horizon", "10", "--json"],
                          capsys)
    assert code in (0, None), err
    (row,) = json.loads(out)  # both chefs asked for (the default), the cook's seat played: chef 0 only
    assert row["agent"] == "handover-cook:matched:0" and row["agent_index"] == 0 and row["games"] == 1
    assert [r["partners"] for r in test_ledger.read(ledger)] == [["handover:top-taker-test0"]]  # the test split's use


def test_each_family_trains_and_ships_the_recipe_chosen_on_its_validation_partners():
    assert recipe_for(LAYOUT) == "scratch" and recipe_for("signal_split") == "finetune"
    assert recipe_for(LAYOUT, "bc") == "bc"  # --recipe given: that one
    for lay in ("signal_split", *LAYOUTS):  # the shipped library was made by that default
        assert recipe_of(lay) == recipe_for(lay), lay
