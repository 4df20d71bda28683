"""The hidden-order testbed's partners and MESH's recognition on them: a partner keeps its class's
convention (and a switching one swaps it), the classes look alike pooled, and the project's HMM +
K-means pipeline recovers the classes from team games alone."""

from __future__ import annotations

import numpy as np
import pytest

from mesh.env.layout import load_layout
from mesh.errors import MeshError
from mesh.experiments.hidden.agents import partner
from mesh.experiments.hidden.cooks import SignalCook
from mesh.experiments.hidden.data import team_games
from mesh.experiments.hidden.partners import CLASSES, SignalPartner, Style, styles_of
from mesh.experiments.hidden.recognise import recognise
from mesh.rollouts.play import play

LAYOUT = "signal_split"


def _exact(label: int, wait: bool = True) -> Style:
    """A partner of class ``label`` that never idles or acts at random."""
    return Style(name=f"exact-{label}", label=label, split="test", dwell=5, wait_on_signal=wait, dish_at=3,
                 idle=0.0, epsilon=0.0)


def _games(cook: str, mate: SignalPartner, n: int = 6, horizon: int = 400):
    lay = load_layout(LAYOUT)
    return play(SignalCook(cook, seed=0), mate, lay, n, seed=0, agent_index=1 - lay.order_seer, horizon=horizon)


@pytest.mark.parametrize("label", [0, 1])
@pytest.mark.parametrize("wait", [True, False])
def test_a_partner_keeps_its_convention(label, wait):
    mate = SignalPartner([_exact(label, wait)], seed=1)
    matched, wrong = _games(f"matched:{label}", mate), _games(f"matched:{1 - label}", mate)
    assert matched.soups.sum() >= 6 * 4 and matched.wrong.sum() == 0  # read with its convention, every soup pays
    assert wrong.soups.sum() == 0 and wrong.wrong.sum() >= 6 * 4  # read with the other, none does


def test_a_switching_partner_swaps_its_convention_half_way():
    mate = SignalPartner([_exact(0)], seed=1, switch_at=200)
    roll = _games("matched:0", mate)
    paid, unpaid = roll.right.sum(axis=1), roll.wrong.sum(axis=1)  # per step, over games
    assert paid[:200].sum() > 0 and unpaid[:200].sum() == 0
    assert unpaid[200:].sum() > 0 and paid[300:].sum() == 0  # soups signalled after the swap are read wrongly


def test_pooled_over_classes_the_signal_says_nothing():
    """A cook that reads every partner with one convention is right about half the time."""
    styles = styles_of("test")
    assert sorted(s.label for s in styles) == [0] * 5 + [1] * 5
    one = _games("matched:0", SignalPartner(styles, seed=1, games_per_member=2), n=20)
    share = one.soups.sum() / (one.soups.sum() + one.wrong.sum())
    assert 0.35 < share < 0.65


def test_splits_hold_disjoint_styles_of_both_classes():
    names = {split: {s.name for s in styles_of(split)} for split in ("train", "validation", "test")}
    assert not (names["train"] & names["test"]) and not (names["validation"] & names["test"])
    for split in names:
        assert {s.label for s in styles_of(split)} == set(range(len(CLASSES)))


def test_recognition_recovers_the_classes_from_team_games():
    games = team_games(LAYOUT, "validation", games_per_partner=4, seed=0)
    rec = recognise(games)
    assert rec.ari >= 0.9 and rec.k == len(CLASSES)
    by_class = {c: {rec.partner_cluster[s.name] for s in styles_of("validation") if s.label == c} for c in (0, 1)}
    assert all(len(v) == 1 for v in by_class.values()) and by_class[0] != by_class[1]


def test_unknown_partner_or_kitchen_is_one_sentence():
    lay = load_layout(LAYOUT)
    with pytest.raises(MeshError, match="unknown signalling partner 'nobody'"):
        partner("nobody", lay)
    with pytest.raises(MeshError, match="unknown testbed kitchen 'cramped_room'"):
        partner("test", load_layout("cramped_room"))
    with pytest.raises(MeshError, match="unknown cook 'sideways'"):
        SignalCook("sideways")
    assert np.isfinite(len(styles_of()))
