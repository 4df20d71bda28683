"""The study configuration: study.toml, validated into a :class:`StudyConfig`."""

from __future__ import annotations

import os
import re
import secrets
import tomllib
from dataclasses import dataclass, fields, replace
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

from mesh.agents.registry import agent_names
from mesh.env.layout import ONION_DISP, TOMATO_DISP, Layout, load_layout
from mesh.env.orders import DEFAULT_KINDS, check_kinds
from mesh.errors import LayoutError
from mesh.layout_names import FIXED_AGENT_SEATS
from mesh.study.errors import StudyConfigError
from mesh.study.texts import mode_texts

ADMIN_ENV = "MESH_STUDY_ADMIN_TOKEN"
# human-agent: every round with an agent; human-human: every round with another participant (paired
# in a lobby); mixed: a block of rounds with another participant and the rounds with agents.
MODES = ("human-agent", "human-human", "mixed")
TEST_PID_RE = re.compile(r"[A-Za-z0-9_.\-]{1,64}")  # the form of any participant id (mesh.study.web.PID_RE)
SEERS = (0, 1, "human", "agent")
KIND_DISPENSERS = {"onion": ONION_DISP, "tomato": TOMATO_DISP}
# The handover kitchens' partners (scripts of chef 1's seat): never the study's agent there, which sits
# in chef 0's seat (FIXED_AGENT_SEATS); the participant plays the partner's side.
SEAT_PARTNERS = ("handover", "handover-switch")


@dataclass(frozen=True)
class LayoutOrders:
    """Orders on one layout (``[orders.<layout>]`` in study.toml; :mod:`mesh.env.orders`): an order per
    soup, one of ``kinds``, shown to the ``seer`` only (chef 0 or 1, or in human-agent rounds the
    ``"human"`` or the ``"agent"``); the ordered soup pays ``value``, any other soup 0.

    ``chef``: on a layout with hidden orders (``hidden_orders`` in its .layout file) the chef who sees
    them there (``Layout.order_seer``), else -1. There the seats follow from it: with seer ``"human"``
    (the default) the participant plays that chef and the agent the other one, with ``"agent"`` the
    agent plays it, and pairs see the orders in that chef's seat (:meth:`StudyConfig.agent_seat`).
    ``kinds`` empty: the layout's kinds (or onion and tomato)."""

    layout: str
    seer: int | str = "human"
    kinds: tuple[str, ...] = ()
    value: float = 20.0
    chef: int = -1

    def seer_chef(self, agent_index: int | None) -> int:
        """The chef who sees the orders in a round whose agent plays ``agent_index`` (None: a pair round)."""
        if isinstance(self.seer, int):
            return self.seer
        if self.chef >= 0:
            return self.chef  # the seats are arranged around the layout's seer (StudyConfig.agent_seat)
        if agent_index is None:
            raise StudyConfigError(f"orders on '{self.layout}': a human-human round needs seer = 0 or 1.")
        return 1 - agent_index if self.seer == "human" else agent_index

    def agent_seat(self, position: int) -> int:
        """The chef the agent plays on this layout when the study puts agents at ``position``."""
        if self.chef < 0 or isinstance(self.seer, int):
            return position
        return self.chef if self.seer == "agent" else 1 - self.chef

    def settings(self) -> dict[str, Any]:
        out = {"layout": self.layout, "seer": self.seer, "kinds": list(self.kinds), "value": self.value}
        return out if self.chef < 0 else {**out, "chef": self.chef}


def _layout_or_none(name: str) -> Layout | None:
    try:
        return load_layout(name)
    except LayoutError:
        return None


@dataclass(frozen=True)
class StudyConfig:
    """All settings of a study; see the shipped ``study.toml`` for their meaning."""

    title: str = "Cooking with an AI partner"
    step_ms: float = 150.0
    round_s: float = 60.0
    tutorial_s: float = 90.0
    layouts: tuple[str, ...] = ("cramped_room", "asymmetric_advantages", "coordination_ring",
                                "forced_coordination", "counter_circuit")
    agents: tuple[str, ...] = ("mesh", "baseline")
    labels: tuple[str, ...] = ("A", "B")
    agent_index: int = 1
    counterbalance_agent_index: bool = False
    tutorial: bool = True
    tutorial_layout: str = "cramped_room"
    tutorial_agent: str = "stay"
    rules: str = "2019"
    min_key_presses: int = 10
    completion_code: str = ""
    redirect_url: str = ""
    pid_params: tuple[str, ...] = ("pid", "PROLIFIC_PID")
    require_pid: bool = False
    allow_list: tuple[str, ...] = ()
    allow_list_file: str = ""
    max_participants: int = 0
    new_sessions_per_minute: int = 120
    new_sessions_per_client_per_minute: int = 10
    pid_format: str = "prolific"
    test_pids: tuple[str, ...] = ()
    consent_hold_min: float = 5.0
    slot_timeout_min: float = 30.0
    admin_token: str = ""
    consent_text: str = ""
    instructions_text: str = ""
    debrief_text: str = ""
    demographics: bool = True
    gender_options: tuple[str, ...] = ("Female", "Male", "Transgender", "Non-binary", "Other",
                                       "Prefer not to say")
    min_age: int = 18
    max_age: int = 100
    device_check: bool = True
    min_screen_width: int = 900
    likert: tuple[str, ...] = ()
    preference_question: str = "Which partner did you prefer in this kitchen?"
    agent_seed: int = 0
    flush_s: float = 1.0
    max_games: int = 200
    db: str = ""
    # human-human play (docs/study.md, "Human-human studies")
    mode: str = "human-agent"
    pair_layouts: tuple[str, ...] = ()
    pair_block: str = "first"
    lobby_timeout_s: float = 120.0
    pair_countdown_s: float = 3.0
    partner_left: str = "requeue"
    # orders one chef sees, per layout ([orders.<layout>] tables; docs/engine.md, "Orders")
    orders: tuple[LayoutOrders, ...] = ()
    # simulated participants only (``mesh study simulate``): games step when the bots have sent their
    # step, never on a timer, and stored times are simulated time (mesh.study.clock); a browser never
    # sends steps, so a real study must leave it off
    lockstep: bool = False

    @property
    def round_steps(self) -> int:
        return max(1, round(self.round_s * 1000.0 / self.step_ms))

    @property
    def tutorial_steps(self) -> int:
        return max(1, round(self.tutorial_s * 1000.0 / self.step_ms))

    @property
    def has_agent_rounds(self) -> bool:
        """Whether participants play rounds with the configured agents (modes human-agent and mixed)."""
        return self.mode != "human-human"

    @property
    def has_pair_rounds(self) -> bool:
        """Whether participants play rounds with each other (modes human-human and mixed)."""
        return self.mode != "human-agent"

    @property
    def pair_layout_list(self) -> tuple[str, ...]:
        """The layouts pairs play: ``pair_layouts``, or ``layouts`` when that is empty."""
        return self.pair_layouts or self.layouts

    @property
    def step_s(self) -> float:
        return self.step_ms / 1000.0

    def resolved_admin_token(self) -> str:
        return self.admin_token or os.environ.get(ADMIN_ENV, "")

    @cached_property
    def layout_orders(self) -> tuple[LayoutOrders, ...]:
        """The orders of every played layout that has them: the ``[orders.<layout>]`` tables, and a
        layout with ``hidden_orders`` gets its own (its seer chef, its kinds, seer ``"human"``) without
        one; a table on such a layout overrides what it sets (docs/study.md, "Hidden-order kitchens")."""
        given = {o.layout: o for o in self.orders}
        played = [*self.layouts, *self.pair_layouts, self.tutorial_layout, *given]
        out = []
        for name in dict.fromkeys(played):
            lay = _layout_or_none(name)
            hidden = lay is not None and lay.order_seer >= 0
            if name not in given and not hidden:
                continue
            o = given.get(name) or LayoutOrders(layout=name)
            kinds = o.kinds or (lay.order_kinds if hidden else DEFAULT_KINDS)
            out.append(replace(o, kinds=tuple(kinds), chef=lay.order_seer if hidden else -1))
        return tuple(out)

    def orders_for(self, layout: str) -> LayoutOrders | None:
        """The orders of ``layout`` (as the config names it): :attr:`layout_orders`, or None."""
        return next((o for o in self.layout_orders if o.layout == layout), None)

    def agent_seat(self, layout: str, position: int) -> int:
        """The chef the agent plays on ``layout`` when the condition puts agents at ``position``: on the
        testbed's handover kitchens always its robot's (:data:`mesh.layout_names.FIXED_AGENT_SEATS`), on a
        hidden-order kitchen the seat its orders fix (:meth:`LayoutOrders.agent_seat`), else ``position``."""
        if layout in FIXED_AGENT_SEATS:
            return FIXED_AGENT_SEATS[layout]
        o = self.orders_for(layout)
        return position if o is None else o.agent_seat(position)

    def label_of(self, agent: str) -> str:
        return self.labels[self.agents.index(agent)]

    def allowed_pids(self) -> frozenset[str] | None:
        """The allow-list (``allow_list`` plus one pid per line of ``allow_list_file``); None: anyone."""
        if not self.allow_list and not self.allow_list_file:
            return None
        pids = set(self.allow_list)
        if self.allow_list_file:
            text = Path(self.allow_list_file).read_text(encoding="utf-8")
            pids |= {ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")}
        return frozenset(pids)

    def public_settings(self) -> dict[str, Any]:
        """Every setting except secrets (what the export and the database record of a server run keep)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "admin_token"}
        out["orders"] = [o.settings() for o in self.layout_orders]
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}

    def with_overrides(self, **kw: Any) -> StudyConfig:
        cfg = replace(self, **kw)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        """Raise :class:`StudyConfigError` naming the first bad setting."""
        if not 5 <= self.step_ms <= 5000:
            raise StudyConfigError(f"step_ms must lie between 5 and 5000, got {self.step_ms}.")
        if not 0 < self.round_s <= 3600 or not 0 < self.tutorial_s <= 3600:
            raise StudyConfigError("round_s and tutorial_s must be positive numbers of seconds (at most 3600).")
        if not self.layouts:
            raise StudyConfigError("layouts must name at least one layout.")
        if len(set(self.layouts)) != len(self.layouts):
            raise StudyConfigError("layouts must not repeat a layout.")
        if self.mode not in MODES:
            raise StudyConfigError(f"mode must be one of {', '.join(MODES)}, got '{self.mode}'.")
        if self.pair_block not in ("first", "last"):
            raise StudyConfigError("pair_block must be 'first' or 'last'.")
        if self.partner_left not in ("requeue", "finish"):
            raise StudyConfigError("partner_left must be 'requeue' or 'finish'.")
        if not 5 <= self.lobby_timeout_s <= 3600:
            raise StudyConfigError("lobby_timeout_s must lie between 5 and 3600 seconds.")
        if not 0 <= self.pair_countdown_s <= 30:
            raise StudyConfigError("pair_countdown_s must lie between 0 and 30 seconds.")
        if len(set(self.pair_layouts)) != len(self.pair_layouts):
            raise StudyConfigError("pair_layouts must not repeat a layout.")
        for name in (*self.layouts, *self.pair_layouts, self.tutorial_layout):
            try:
                load_layout(name)
            except LayoutError as exc:
                raise StudyConfigError(f"study config: {exc}") from None
        if not self.agents or len(set(self.agents)) != len(self.agents):
            raise StudyConfigError("agents must name at least one agent, each once.")
        if len(self.labels) != len(self.agents) or len(set(self.labels)) != len(self.labels):
            raise StudyConfigError("labels must give one distinct label per agent.")
        known = agent_names()
        for a in (*self.agents, self.tutorial_agent):
            if a.partition(":")[0] not in known:
                raise StudyConfigError(f"unknown agent '{a}' in the study config; known agents: {', '.join(known)}.")
        if self.agent_index not in (0, 1):
            raise StudyConfigError("agent_index must be 0 or 1.")
        self._validate_fixed_seats()
        if self.rules not in ("2019", "new"):
            raise StudyConfigError("rules must be '2019' or 'new'.")
        if len(self.likert) != 4:
            raise StudyConfigError("likert must list the four questionnaire items.")
        if self.redirect_url and not self.redirect_url.startswith(("https://", "http://")):
            raise StudyConfigError("redirect_url must start with https:// or http://.")
        if not self.gender_options:
            raise StudyConfigError("gender_options must list at least one option.")
        if not 0 <= self.min_age <= self.max_age <= 130:
            raise StudyConfigError("min_age and max_age must satisfy 0 <= min_age <= max_age <= 130.")
        if self.max_participants < 0 or self.new_sessions_per_minute < 1 or not 1 <= self.slot_timeout_min <= 10_000:
            raise StudyConfigError("max_participants must be >= 0 (0: no cap), new_sessions_per_minute >= 1 and "
                                   "slot_timeout_min between 1 and 10000 minutes.")
        if any(not TEST_PID_RE.fullmatch(p) for p in self.test_pids):
            raise StudyConfigError("test_pids must be participant ids of 1 to 64 letters, digits, '.', '_' or '-'.")
        if self.pid_format not in ("prolific", "any"):
            raise StudyConfigError("pid_format must be 'prolific' (24 hexadecimal characters) or 'any'.")
        if self.new_sessions_per_client_per_minute < 1 or not 0.5 <= self.consent_hold_min <= self.slot_timeout_min:
            raise StudyConfigError("new_sessions_per_client_per_minute must be >= 1 and consent_hold_min between "
                                   "0.5 minutes and slot_timeout_min.")
        if self.min_screen_width < 0:
            raise StudyConfigError("min_screen_width must be a non-negative number of pixels.")
        if self.allow_list_file and not Path(self.allow_list_file).is_file():
            raise StudyConfigError(f"the allow-list file '{self.allow_list_file}' does not exist.")
        if self.min_key_presses < 0 or self.max_games < 1 or not 0.05 <= self.flush_s <= 60:
            raise StudyConfigError("min_key_presses, max_games and flush_s must be sensible positive numbers.")
        self._validate_orders()

    def _validate_fixed_seats(self) -> None:
        """Refuse a handover partner (:data:`SEAT_PARTNERS`) as the agent of a handover kitchen's rounds
        or tutorial: the agent plays chef 0 there, the cook's seat."""
        plays = [(a, lay) for lay in self.layouts for a in self.agents] if self.has_agent_rounds else []
        if self.tutorial:
            plays.append((self.tutorial_agent, self.tutorial_layout))
        for agent, layout in plays:
            if layout in FIXED_AGENT_SEATS and agent.partition(":")[0] in SEAT_PARTNERS:
                raise StudyConfigError(f"agent '{agent}' on {layout}: on the handover kitchens the agent plays "
                                       f"chef {FIXED_AGENT_SEATS[layout]}, the cook, and '{agent}' is a partner "
                                       f"(chef 1's script, the participant's side); name a cook, e.g. "
                                       f"handover-cook:adaptive.")

    def _validate_orders(self) -> None:
        played = {*self.layouts, *self.pair_layouts, self.tutorial_layout}
        paired = set(self.pair_layout_list) if self.has_pair_rounds else set()
        if len({o.layout for o in self.orders}) != len(self.orders):
            raise StudyConfigError("orders must not name a layout twice.")
        for o in self.orders:
            if o.layout not in played:
                raise StudyConfigError(f"orders on '{o.layout}': the study plays no such layout (layouts, "
                                       f"pair_layouts or tutorial_layout).")
        for o in self.layout_orders:
            where = f"orders on '{o.layout}'"
            if o.seer not in SEERS or isinstance(o.seer, bool):
                raise StudyConfigError(f"{where}: seer must be 0, 1, \"human\" or \"agent\", got {o.seer!r}.")
            if isinstance(o.seer, str) and o.layout in paired and o.chef < 0:
                raise StudyConfigError(f"{where}: pairs play this layout, so seer must be chef 0 or 1.")
            try:
                check_kinds(o.kinds)
            except ValueError as exc:
                raise StudyConfigError(f"{where}: {exc}") from None
            terrain = set(load_layout(o.layout).terrain.tolist())
            missing = [k for k in o.kinds if KIND_DISPENSERS[k] not in terrain]
            if missing:
                raise StudyConfigError(f"{where}: the kitchen has no {' or '.join(missing)} dispenser for "
                                       f"those orders.")
            if not 0 < o.value <= 1000:
                raise StudyConfigError(f"{where}: value must be a positive number of points (at most 1000).")
        fixed = [lay for lay in self.layouts if self.agent_seat(lay, 0) == self.agent_seat(lay, 1)]
        if self.counterbalance_agent_index and self.has_agent_rounds and len(fixed) == len(self.layouts):
            raise StudyConfigError("counterbalance_agent_index cannot cross the chef positions: every layout fixes "
                                   "the seats (on hidden-order kitchens the orders fix the seats, seer = 0 or 1 in "
                                   "[orders.<layout>] frees them; on handover kitchens the agent is always chef 0).")


def _orders(value: Any, where: str) -> tuple[LayoutOrders, ...]:
    """``[orders.<layout>]`` tables (seer, kinds, value) as :class:`LayoutOrders` (checked in validate)."""
    if isinstance(value, tuple | list) and all(isinstance(v, LayoutOrders) for v in value):
        return tuple(value)  # already parsed (with_overrides, load_config's overrides)
    if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
        raise StudyConfigError(f"{where}: orders must be tables [orders.<layout>] with seer, kinds and value.")
    out = []
    for layout, spec in value.items():
        unknown = sorted(set(spec) - {"seer", "kinds", "value"})
        if unknown:
            raise StudyConfigError(f"{where}: orders on '{layout}' has unknown setting '{unknown[0]}'.")
        kinds, val = spec.get("kinds", []), spec.get("value", 20.0)
        if not isinstance(kinds, list) or isinstance(val, bool) or not isinstance(val, int | float):
            raise StudyConfigError(f"{where}: orders on '{layout}' needs kinds as a list of names and value as "
                                   f"a number.")
        out.append(LayoutOrders(layout=str(layout), seer=spec.get("seer", "human"),
                                kinds=tuple(str(k) for k in kinds), value=float(val)))
    return tuple(out)


def _coerce(raw: dict, where: str) -> dict:
    names = {f.name: f for f in fields(StudyConfig)}
    out: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in names:
            raise StudyConfigError(f"{where}: unknown setting '{key}'.")
        if key == "orders":
            out[key] = _orders(value, where)
            continue
        default = getattr(StudyConfig(), key)
        try:
            if isinstance(default, tuple):
                if not isinstance(value, list):
                    raise TypeError
                value = tuple(str(v) for v in value)
            elif isinstance(default, bool):
                if not isinstance(value, bool):
                    raise TypeError
            elif isinstance(default, int):
                if isinstance(value, bool) or not isinstance(value, int):
                    raise TypeError
            elif isinstance(default, float):
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise TypeError
                value = float(value)
            elif isinstance(default, str) and not isinstance(value, str):
                raise TypeError
        except TypeError:
            raise StudyConfigError(f"{where}: setting '{key}' has the wrong type "
                                   f"({type(value).__name__}, expected {type(default).__name__}).") from None
        out[key] = value
    return out


def default_config_text() -> str:
    return (resources.files("mesh.study") / "static" / "study.toml").read_text(encoding="utf-8")


def load_config(path: str | Path | None = None, **overrides: Any) -> StudyConfig:
    """The shipped defaults, updated by the TOML file at ``path`` and then by ``overrides``."""
    shipped = tomllib.loads(default_config_text())
    raw = dict(shipped)
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            raise StudyConfigError(f"the study config '{p}' cannot be read.") from None
        try:
            raw.update(tomllib.loads(text))
        except tomllib.TOMLDecodeError as exc:
            raise StudyConfigError(f"the study config '{p}' is not valid TOML ({exc}).") from None
    raw.update(overrides)
    raw = mode_texts(raw, shipped)  # texts left at the shipped wording follow the study's mode
    cfg = StudyConfig(**_coerce(raw, str(path or "study.toml")))
    cfg.validate()
    return cfg


def new_token() -> str:
    return secrets.token_urlsafe(24)
