"""The hidden-order testbed's partners and cooks by name (the ``mesh.agents`` entry point ``hidden``).

* ``signal:<split>`` (``signal:train``, ``signal:validation``, ``signal:test``): every signalling
  partner of that split, one per block of games (``mesh evaluate`` reports per partner);
  ``signal:<style>`` (e.g. ``signal:left-onion-5``): one partner;
  ``signal-switch:<split>``: the same partners, each swapping its convention half-way (step 200);
* ``signal-cook:<mode>``: the scripted cook of :mod:`mesh.experiments.hidden.cooks`
  (``matched:0``, ``matched:1``, ``onion``, ``tomato``, ``coin``, ``adaptive``, ``permuted``).

They play only on the hidden-order kitchens (``signal_*``); elsewhere the name is refused in one
sentence.
"""

from __future__ import annotations

from mesh.agents.registry import register
from mesh.env.layout import Layout
from mesh.experiments.hidden.cooks import SignalCook
from mesh.experiments.hidden.kitchens import LAYOUTS, kitchen
from mesh.experiments.hidden.partners import SignalPartner, draw_styles

SPLITS = ("train", "validation", "test")
SWITCH_AT = 200


class UnknownPartnerError(ValueError):
    """Raised for a signalling partner name that names no split or style."""


def partner(arg: str | None, layout: Layout, seed: int | None = None, switch_at: int | None = None) -> SignalPartner:
    """The partners named ``arg`` (a split or one style's name) on ``layout``."""
    from mesh.errors import MeshError  # noqa: PLC0415  the registry's error type for a bad name

    kitchen(layout.name)  # refuses a layout that is not a hidden-order kitchen
    styles = draw_styles()
    if arg in SPLITS:
        chosen = [s for s in styles if s.split == arg]
    else:
        chosen = [s for s in styles if s.name == arg]
    if not chosen:
        raise MeshError(f"unknown signalling partner '{arg}'; name a split ({', '.join(SPLITS)}) or a style "
                        f"({styles[0].name} … {styles[-1].name}).")
    tag = "signal-switch" if switch_at is not None else "signal"
    return SignalPartner(chosen, seed=seed, switch_at=switch_at, name=f"{tag}:{arg}")


def _signal(layout: Layout, arg: str | None = None, seed: int | None = None, **kw) -> SignalPartner:
    return partner(arg, layout, seed)


def _switch(layout: Layout, arg: str | None = None, seed: int | None = None, **kw) -> SignalPartner:
    return partner(arg, layout, seed, switch_at=SWITCH_AT)


def _cook(layout: Layout, arg: str | None = None, seed: int | None = None, **kw) -> SignalCook:
    kitchen(layout.name)
    return SignalCook(arg or "", seed=seed)


register("signal", _signal, layouts=LAYOUTS)
register("signal-switch", _switch, layouts=LAYOUTS)
register("signal-cook", _cook, layouts=LAYOUTS)
