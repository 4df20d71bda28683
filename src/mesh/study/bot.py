"""Bot participants that go through the real server protocol (HTTP + WebSocket).

A bot plays the human's chef with an agent (a noisy "greedy" cook by default; ``"keys"`` presses
random keys without reading the state), pressing a key only when its action is not "stay", and
answers the questionnaires from :class:`AnswerModel`. On a hidden-order kitchen (the testbed's
``signal_*`` layouts) it plays, by default, a signalling partner (:data:`TESTBED_AGENTS`) in the
seer's seat and the adaptive scripted cook in the cook's; there its agent is given the order the
frames carry (to the seer only) and each step's events (:mod:`mesh.study.frame_events`). On a
handover kitchen (``handover_*``) it plays a handover partner in chef 1's seat and the adaptive
handover cook in chef 0's (:data:`HANDOVER_AGENTS`), its agent given each step's events too; the
partner is one style of the split, drawn once per bot (:meth:`Bot.played_name`), so that simulated
participants differ in their convention and each keeps its own over the rounds.

Against a lockstep server (``lockstep = true``; the ``round`` message says so) the bot sends
``{"type": "step", "t": t}`` after its key for each frame, and its key times are the frame's
simulated time: what it plays then depends on its seed and the game, not on the machine's speed.
:class:`Turns` orders the bots of one simulation where the server serves first come, first served
(new sessions take the lowest free slot; the lobby pairs the first two waiting).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import random
import time
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np
import websockets

from mesh.agents import make_agent
from mesh.agents.registry import agent_layouts
from mesh.env.features import featurize
from mesh.env.layout import load_layout, parse_layout
from mesh.env.state import STAY
from mesh.layout_names import HANDOVER_KITCHENS
from mesh.study.frame_events import FrameStepper, order_obs
from mesh.study.protocol import decode_state

KEYS_ONLY = "keys"  # a human_agent that presses random keys without reading the state (cheap, for load)
DEFAULT_HUMAN_AGENT = "greedy:0.15"
# The simulated participant's agent on a hidden-order kitchen of the testbed, by its seat (the
# agents the ``hidden`` plugin registers; human_agent, when given, is played everywhere instead).
TESTBED_AGENTS = {"seer": "signal:train", "cook": "signal-cook:adaptive"}
# ... and on a handover kitchen, by its chef (no orders there: the partner is chef 1, the cook chef 0)
HANDOVER_AGENTS = {1: "handover:train", 0: "handover-cook:adaptive"}
KEY_OF = {0: "ArrowUp", 1: "ArrowDown", 2: "ArrowRight", 3: "ArrowLeft", 5: " "}


@dataclass
class AnswerModel:
    """How simulated participants answer.

    Likert item k of a round: ``round(3.0 + 0.15 * (soups - 4) + effect * [agent is favoured] + b + e)``
    clipped to 1..5, with a per-participant bias b ~ N(0, 0.5) shared by the four items and item noise
    e ~ N(0, noise). Preference after a layout: the agent with more soups in that layout, chosen with
    probability ``sigmoid(0.8 * soup difference + 2 * effect * ±1 for the favoured agent)``.
    """

    favoured: str | None = None
    effect: float = 0.0
    noise: float = 0.6
    rng: np.random.Generator = field(default_factory=np.random.default_rng)

    def __post_init__(self) -> None:
        self.bias = float(self.rng.normal(0, 0.5))

    def likert(self, agent: str, soups: int) -> list[int]:
        mean = 3.0 + 0.15 * (soups - 4) + (self.effect if agent == self.favoured else 0.0) + self.bias
        return [int(np.clip(round(mean + self.rng.normal(0, self.noise)), 1, 5)) for _ in range(4)]

    def preference(self, options: list[tuple[str, str, int]]) -> str:
        """``options``: (label, agent, soups) for each agent of the layout; returns a label."""
        if len(options) == 1:
            return options[0][0]
        (la, aa, sa), (lb, ab, sb) = options[0], options[1]
        z = 0.8 * (sa - sb)
        if self.favoured == aa:
            z += 2 * self.effect
        elif self.favoured == ab:
            z -= 2 * self.effect
        p = 1.0 / (1.0 + math.exp(-z))
        return la if self.rng.random() < p else lb


class Turns:
    """A fixed order for the bots' first-come-first-served requests: turn 0 opens the session, turn
    ``1 + k`` asks for the ``k``-th round (``start``, or ``join`` for one with a partner). Bot ``i``
    takes turn ``k`` once every bot has taken its turns before ``k`` and bots ``0..i-1`` their turn
    ``k`` (a bot that has ended no longer holds anyone back). So sessions get their slots, rounds
    their ids and pairs their partners in the same order however fast each bot runs."""

    SESSION = 0

    def __init__(self, n: int):
        self.progress: list[tuple[float, int]] = [(self.SESSION, i) for i in range(n)]  # each bot's next turn
        self.changed = asyncio.Condition()

    async def wait(self, i: int, turn: int) -> None:
        """Until bot ``i`` may take ``turn``."""
        async with self.changed:
            await self.changed.wait_for(
                lambda: all(p > (turn, i) for j, p in enumerate(self.progress) if j != i))

    async def done(self, i: int, turn: int) -> None:
        """Bot ``i`` has taken ``turn`` (the server answered it)."""
        async with self.changed:
            self.progress[i] = (turn + 1, i)
            self.changed.notify_all()

    async def leave(self, i: int) -> None:
        """Bot ``i`` takes no more turns (finished, ended early or failed)."""
        async with self.changed:
            self.progress[i] = (math.inf, i)
            self.changed.notify_all()


@dataclass
class BotResult:
    pid: str
    completed: bool = False
    rounds: list[dict] = field(default_factory=list)
    key_presses: int = 0
    frames: int = 0
    code: str = ""
    error: str = ""
    events: list[str] = field(default_factory=list)  # "partner_left", "ended" of human-human rounds


class Bot:
    """One simulated participant."""

    def __init__(self, base: str, pid: str | None = None, *, human_agent: str | None = None, seed: int = 0,
                 answers: AnswerModel | None = None, label_agents: dict[str, str] | None = None,
                 max_stages: int | None = None, press_stay: bool = False,
                 client: httpx.AsyncClient | None = None, label_resolver=None,
                 turns: Turns | None = None, index: int = 0, jitter_s: float = 0.0):
        self.base = base
        self.pid = pid
        self.human_agent = human_agent
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self._styles: dict[str, str] = {}  # a split's partner name -> the style this bot plays (played_name)
        self.answers = answers or AnswerModel(rng=np.random.default_rng(seed + 7))
        self.label_agents = label_agents or {}
        # ``await label_resolver(pid)`` -> {label: agent} for this participant (labels are counterbalanced;
        # the simulator asks the researcher view, since participants never see agent names).
        self.label_resolver = label_resolver
        self.max_stages = max_stages
        self.press_stay = press_stay
        self.token = ""
        self.result = BotResult(pid=pid or "")
        self.played: dict[str, list[tuple[str, int]]] = {}
        self.client = client
        self.turns = turns  # the simulation's order of sessions and lobby joins (None: no order)
        self.index = index
        self.opened = 0  # rounds asked for so far
        # a random pause of up to jitter_s before every message (as on a loaded machine), drawn from
        # a generator of its own so that it never changes what the bot plays or answers
        self.jitter_s = jitter_s
        self._jitter = random.Random()

    async def _pause(self) -> None:
        if self.jitter_s:
            await asyncio.sleep(self._jitter.random() * self.jitter_s)

    async def _send(self, ws, text: str) -> None:  # noqa: ANN001
        await self._pause()
        await ws.send(text)

    async def _post(self, client: httpx.AsyncClient, path: str, body: dict) -> dict:
        await self._pause()
        r = await client.post(self.base + path, json=body, headers={"Authorization": f"Bearer {self.token}"} if self.token else {})
        r.raise_for_status()
        return r.json()

    async def run(self) -> BotResult:
        try:
            return await self._run()
        finally:
            if self.turns is not None:
                await self.turns.leave(self.index)

    async def _run(self) -> BotResult:
        try:
            async with contextlib.AsyncExitStack() as stack:
                client = self.client or await stack.enter_async_context(
                    httpx.AsyncClient(base_url=self.base, timeout=30))
                body: dict[str, Any] = {"pid": self.pid} if self.pid else {}
                if self.turns is not None:
                    await self.turns.wait(self.index, Turns.SESSION)
                st = await self._post(client, "/api/session", body)
                if self.turns is not None:
                    await self.turns.done(self.index, Turns.SESSION)
                self.token, self.result.pid = st["token"], st["pid"]
                if self.label_resolver is not None:
                    self.label_agents = await self.label_resolver(self.result.pid)
                ws_url = self.base.replace("http://", "ws://") + "/ws?token=" + self.token
                async with websockets.connect(ws_url, max_size=2**20, open_timeout=30) as ws:
                    n = 0
                    while st["stage"]["kind"] != "done":
                        if self.max_stages is not None and n >= self.max_stages:
                            return self.result
                        st = await self._stage(client, ws, st)
                        n += 1
                self.result.completed = True
                self.result.code = st["stage"].get("code", "")
        except Exception as exc:  # noqa: BLE001 - reported, not raised: one bot's failure is data
            self.result.error = f"{exc.__class__.__name__}: {exc}"
        return self.result

    async def _stage(self, client, ws, st: dict) -> dict:
        s, idx = st["stage"], st["stage_index"]
        kind = s["kind"]
        if kind in ("tutorial", "round", "pair"):
            await self.play(ws, pair=kind == "pair")
            r = await client.get(self.base + "/api/state", headers={"Authorization": f"Bearer {self.token}"})
            r.raise_for_status()
            return r.json()
        if kind == "consent":
            answer: dict = {"agree": True}
        elif kind == "instructions":
            answer = {}
        elif kind == "demographics":
            opts = s["gender_options"]
            answer = {"age": int(self.rng.integers(max(18, s["min_age"]), min(70, s["max_age"]) + 1)),
                      "gender": opts[int(self.rng.integers(len(opts)))]}
        elif kind == "check":
            answer = {"keys": ["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight"], "width": max(1280, s["min_width"]),
                      "height": 800, "touch": False, "ua": "mesh-bot"}
        elif kind == "likert":
            agent = self.label_agents.get(s["label"], s["label"])
            soups = self.result.rounds[-1]["soups"] if self.result.rounds else 0
            answer = {"q": self.answers.likert(agent, soups)}
        elif kind == "preference":
            layout = self.result.rounds[-1]["layout"] if self.result.rounds else ""
            opts = [(lab, self.label_agents.get(lab, lab), dict(self.played.get(layout, [])).get(lab, 0))
                    for lab in s["options"]]
            answer = {"choice": self.answers.preference(opts)}
        else:
            raise RuntimeError(f"unknown stage {kind}")
        return await self._post(client, "/api/submit", {"stage_index": idx, "kind": kind, "answer": answer})

    def agent_name(self, layout, human: int) -> str:  # noqa: ANN001 - a Layout
        """The agent this bot plays in chef ``human``'s seat on ``layout``: ``human_agent`` if given,
        else on a testbed kitchen the seat's :data:`TESTBED_AGENTS` (:data:`HANDOVER_AGENTS`), else
        :data:`DEFAULT_HUMAN_AGENT`."""
        if self.human_agent is not None:
            return self.human_agent
        if layout.order_seer >= 0 and layout.name in (agent_layouts(TESTBED_AGENTS["seer"]) or ()):
            return TESTBED_AGENTS["seer" if human == layout.order_seer else "cook"]
        if layout.name in HANDOVER_KITCHENS:
            return HANDOVER_AGENTS[human]
        return DEFAULT_HUMAN_AGENT

    def played_name(self, layout, human: int) -> str:  # noqa: ANN001 - a Layout
        """:meth:`agent_name`, with the handover partner of a split (``handover:train``) made one of that
        split's styles (``handover:<style>``): drawn once per bot from its seed, the same in every round."""
        name = self.agent_name(layout, human)
        if self.human_agent is not None or layout.name not in HANDOVER_KITCHENS or human != 1:
            return name  # the partner's seat only (the cook's is a scripted cook)
        if name not in self._styles:
            styles = make_agent(name, layout).members  # the split's styles, by name
            pick = np.random.default_rng([self.seed, 1]).integers(len(styles))  # self.rng's stream left as it is
            self._styles[name] = f"{name.partition(':')[0]}:{styles[int(pick)]}"
        return self._styles[name]

    async def play(self, ws, pair: bool = False) -> dict:
        """Play the current round over ``ws`` until the server reports it done.

        ``pair``: a round with another participant: join the lobby and wait to be paired; a partner
        who leaves or a lobby time-out ends the call (the caller reads the new stage).
        """
        self.opened += 1
        turn: int | None = self.opened
        if self.turns is not None:
            await self.turns.wait(self.index, turn)
        await self._send(ws, '{"type":"join"}' if pair else '{"type":"start"}')
        layout = agent = None
        human = 0
        lockstep = False
        step_ms = 0.0
        info: dict = {}
        stepper: FrameStepper | None = None  # a testbed kitchen: the agent observes each step
        kinds: tuple[str, ...] = ()
        before = None  # the previous frame's state, order and own action
        while True:
            msg = json.loads(await asyncio.wait_for(ws.recv(), timeout=600 if pair else 60))
            kind = msg.get("type")
            if turn is not None and kind in ("lobby", "round", "partner_left", "ended", "error"):
                if self.turns is not None:
                    await self.turns.done(self.index, turn)
                turn = None
            if kind in ("partner_left", "ended"):
                self.result.events.append(kind)
                return {"kind": kind}
            if kind == "round":
                lm = msg["layout"]
                try:
                    layout = load_layout(lm["name"])
                except Exception:  # noqa: BLE001
                    layout = parse_layout("\n".join(lm["grid"]), name=lm["name"])
                human = msg["human_index"]
                lockstep = bool(msg.get("lockstep", False))
                step_ms = float(msg.get("step_ms", 0.0))
                info = {"layout": lm["name"], "label": msg.get("label", ""), "kind": msg["kind"]}
                if self.human_agent == KEYS_ONLY:
                    continue
                info["bot_agent"] = self.played_name(layout, human)  # what this bot plays
                agent = make_agent(info["bot_agent"], layout, seed=int(self.rng.integers(1 << 30)))
                agent.reset(layout, human)
                if layout.order_seer >= 0 or layout.name in HANDOVER_KITCHENS:
                    stepper = FrameStepper(layout)
                    kinds = tuple(msg.get("order_kinds") or layout.order_kinds)
            elif kind == "s" and (agent is not None or self.human_agent == KEYS_ONLY):
                self.result.frames += 1
                if self.human_agent == KEYS_ONLY:
                    a = int(self.rng.integers(0, 6))
                elif stepper is not None:
                    state, order = decode_state(msg["state"], layout), msg.get("order")
                    if before is not None:
                        res = stepper.between(before[0], state, human, before[2], before[1])
                        if res is not None:
                            agent.observe(None, res)
                    obs = order_obs(layout, state, human, order, kinds) if kinds else featurize(layout, state)
                    a = int(agent.act(state, obs)[0])
                    before = (state, order, a)
                else:
                    a = int(agent.act(decode_state(msg["state"], layout), None)[0])
                # the key's time: the frame's simulated time in lockstep, else this machine's clock
                ts = msg["t"] * step_ms if lockstep else time.time() * 1000.0
                if a != STAY or (self.press_stay and self.human_agent != KEYS_ONLY):
                    self.result.key_presses += 1
                    key = "bot" if self.human_agent == KEYS_ONLY else KEY_OF.get(a, "bot")
                    await self._send(ws, json.dumps({"type": "key", "a": a, "k": key, "ts": round(ts, 1)}))
                if lockstep:
                    await self._send(ws, f'{{"type":"step","t":{int(msg["t"])}}}')
            elif kind == "done":
                info.update(soups=msg["soups"])
                if info["kind"] in ("round", "pair"):
                    self.result.rounds.append(info)
                    self.played.setdefault(info["layout"], []).append((info["label"], msg["soups"]))
                return info
            elif kind == "error":
                raise RuntimeError(msg.get("message", "server error"))
