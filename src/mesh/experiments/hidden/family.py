"""The testbed's two families of strategies the state does not show, and which kitchen holds which.

* ``signal`` (hidden information with a partner's signal): the order of each soup is seen by the
  partner only, who shows it by where it stands, in its class's own convention
  (:mod:`mesh.experiments.hidden.partners`; kitchens ``signal_*``);
* ``handover`` (a convention the state erases): the partner takes onions from one handover counter
  only, and once it has, nothing on the board says which (:mod:`mesh.experiments.hidden.handover`;
  kitchens ``handover_*``).

Everything downstream (training, MESH from data, the evaluation and its report) asks
:func:`family_of` for the parts that differ: partners and their styles, scripted cooks, the
label-given belief, the history tokens, the team data's alphabet and MESH's belief.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from mesh.errors import MeshError
from mesh.experiments.hidden import belief as signal_belief
from mesh.experiments.hidden import cooks as signal_cooks
from mesh.experiments.hidden import data as signal_data
from mesh.experiments.hidden import data_belief as signal_data_belief
from mesh.experiments.hidden import history as signal_history
from mesh.experiments.hidden import kitchens as signal_kitchens
from mesh.experiments.hidden import partners as signal_partners
from mesh.experiments.hidden.handover import belief as handover_belief
from mesh.experiments.hidden.handover import cooks as handover_cooks
from mesh.experiments.hidden.handover import data as handover_data
from mesh.experiments.hidden.handover import history as handover_history
from mesh.experiments.hidden.handover import kitchens as handover_kitchens
from mesh.experiments.hidden.handover import partners as handover_partners


@dataclass(frozen=True)
class Family:
    """The parts of one family (see the module docstring)."""

    name: str
    layouts: tuple[str, ...]
    classes: tuple[str, ...]
    partner_tag: str  # the partners' agent name: ``<tag>:<split>``, ``<tag>-switch:<split>``
    cook_tag: str  # the scripted cooks' agent name: ``<tag>:<mode>``
    scripted: tuple[str, ...]  # the scripted cooks the evaluation plays
    kitchen: Callable
    draw_styles: Callable
    partner: type  # (styles, seed=, games_per_member=, switch_at=, name=)
    cook: type  # (mode, seed=)
    belief: Callable  # (kitchen) -> the label-given belief
    window: Callable  # (layout name) -> EventWindow of the history tokens
    tokens: tuple[str, ...]
    window_size: int
    team_games: Callable
    symbols: tuple[str, ...]
    data_belief: Callable  # (kitchen, models, layout) -> MESH's belief over BC models
    cook_seat: int = 0  # the robot's chef
    recipe: str = "finetune"  # the responses' recipe, chosen on the family's validation partners (benchmarks/hidden_recipe.py)

    def styles_of(self, split: str | None = None) -> list:
        styles = self.draw_styles()
        return styles if split is None else [s for s in styles if s.split == split]


SIGNAL = Family(
    "signal", signal_kitchens.LAYOUTS, signal_partners.CLASSES, "signal", "signal-cook",
    ("signal-cook:matched:0", "signal-cook:matched:1", "signal-cook:coin", "signal-cook:onion",
     "signal-cook:adaptive", "signal-cook:permuted"),
    signal_kitchens.kitchen, signal_partners.draw_styles, signal_partners.SignalPartner, signal_cooks.SignalCook,
    signal_belief.ConventionBelief, signal_history.window, signal_history.TOKENS, signal_history.WINDOW,
    signal_data.team_games, signal_data.SOUP_SYMBOLS,
    lambda k, models, lay: signal_data_belief.DataBelief(k, models, len(lay.order_kinds)),
    signal_kitchens.COOK)
HANDOVER = Family(
    "handover", handover_kitchens.LAYOUTS, handover_partners.CLASSES, "handover", "handover-cook",
    ("handover-cook:matched:0", "handover-cook:matched:1", "handover-cook:coin", "handover-cook:adaptive",
     "handover-cook:permuted"),
    handover_kitchens.kitchen, handover_partners.draw_styles, handover_partners.HandoverPartner,
    handover_cooks.HandoverCook, handover_belief.HandoverBelief, handover_history.window, handover_history.TOKENS,
    handover_history.WINDOW, handover_data.team_games, handover_data.SYMBOLS,
    lambda k, models, lay: handover_data.HandoverDataBelief(k, models), handover_kitchens.COOK, recipe="scratch")
FAMILIES = {f.name: f for f in (SIGNAL, HANDOVER)}
LAYOUTS = SIGNAL.layouts + HANDOVER.layouts  # every testbed kitchen


class UnknownFamilyError(MeshError):
    """A family name that is not one of :data:`FAMILIES`."""


def family_of(layout: str) -> Family:
    """The family whose kitchen ``layout`` is (one sentence naming the testbed's kitchens otherwise)."""
    for fam in FAMILIES.values():
        if layout in fam.layouts:
            return fam
    raise signal_kitchens.UnknownKitchenError(f"unknown testbed kitchen '{layout}'; known: {', '.join(LAYOUTS)}.")


def family(name: str) -> Family:
    """The family named ``name`` (``signal`` or ``handover``)."""
    if name not in FAMILIES:
        raise UnknownFamilyError(f"unknown testbed family '{name}'; known: {', '.join(FAMILIES)}.")
    return FAMILIES[name]


def any_kitchen(layout: str):
    """The kitchen of either family (refusing a layout that is none)."""
    return family_of(layout).kitchen(layout)


__all__ = ["Family", "FAMILIES", "SIGNAL", "HANDOVER", "LAYOUTS", "family_of", "family", "any_kitchen",
           "UnknownFamilyError"]
