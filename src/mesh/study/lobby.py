"""Human-human rounds on the server: the lobby that pairs waiting participants, the pair game's
start, a partner who leaves, and the storing of a finished pair game."""

from __future__ import annotations

import asyncio
import json
import sys
import time

from mesh.study.connection import Connection
from mesh.study.db import Conflict
from mesh.study.game import orders_for
from mesh.study.pairs import HUMAN, PairGame, PairSide
from mesh.study.protocol import layout_message
from mesh.study.state import StudyState

START_DELAY_S = 0.5  # between the "round" message and a game's first step (real-time play)

ENDED_NOTES = {
    "lobby_timeout": "No other participant became free to play with you in time, so the study ends here. "
                     "Thank you for waiting: your completion code is below.",
    "partner_left": "Your partner left the study, so it ends here for you. Your completion code is below.",
}
PARTNER_LEFT = {
    "requeue": "Your partner left, so this round has ended. You are waiting for a new partner; the round "
               "will be played again from the beginning.",
    "finish": "Your partner left, so this round has ended, and the study ends here for you.",
}
# the round errors a participant reads; "retry": false where pressing Start again cannot help (the
# page then moves on to the participant's current stage)
SERVER_FULL = json.dumps({"type": "error", "retry": True, "message": (
    "The study server is running many games right now; please press Start again in a minute.")})
ALREADY_PLAYED = json.dumps({"type": "error", "retry": False, "message": (
    "This round has already been played; the page moves on to what comes next.")})
NO_ROUND = json.dumps({"type": "error", "retry": False, "message": (
    "There is no round to play at this point of the study; the page moves on to what comes next.")})
SAVE_FAILED = json.dumps({"type": "error", "message": (
    "The round could not be saved because of a problem on the study server; it is kept, and you can "
    "play it again from the beginning.")})
PAIRING_FAILED = json.dumps({"type": "error", "message": (
    "The round with your partner could not start because of a problem on the study server, so you are "
    "waiting for another partner (your waiting time goes on).")})


def pair_layout(plan: list[dict], stage: dict, played_first: set[str], played_second: set[str]) -> str:
    """The layout a new pair plays: in the order of the first waiter's plan (from their current
    stage on, then the earlier ones), the first that neither has played, else the first the first
    waiter has not played, else their current stage's. Partners who stay together so play every
    pair layout once, whoever of them waits first each time."""
    order = [s["layout"] for s in plan if s["kind"] == "pair"]
    k = int(stage.get("pair_index", 0))
    order = order[k:] + order[:k]
    for lay in order:
        if lay not in played_first and lay not in played_second:
            return lay
    for lay in order:
        if lay not in played_first:
            return lay
    return stage["layout"]


def current_stage(p: dict) -> tuple[int, dict]:
    """A participant row's stage index and stage (the last one once past the end)."""
    plan = json.loads(p["plan"])
    i = int(p["stage"])
    return i, plan[min(i, len(plan) - 1)]


class Lobby:
    """Participants waiting for a partner, first come first served, and the pair games they start."""

    def __init__(self, study: StudyState):
        self.study = study
        # participant id -> (connection, joined at, time-out timer), in insertion order
        self.waiting: dict[int, tuple[Connection, float, asyncio.TimerHandle]] = {}
        # participant id -> the loop time their lobby time-out ends the session; kept from joining the
        # lobby until a pair game starts, so that a failed pairing does not restart (or lose) the wait
        self.deadlines: dict[int, float] = {}
        self.failed: set[frozenset[int]] = set()  # pairs whose game could not start: not paired again

    async def join(self, conn: Connection) -> None:
        """A participant at a ``pair`` stage asks for a partner: paired with the first one waiting
        (never with themself), else put in the lobby until one comes or the time-out ends the session."""
        if conn.game is not None and not conn.game.finished and not conn.game.cancelled:
            return
        st = self.study.store
        p = await st.call(st.participant, None, None, conn.pk)
        if current_stage(p)[1]["kind"] != "pair":
            conn.push(NO_ROUND)
            return
        if not self.study.is_live(conn):
            return
        self.enqueue(conn)

    def enqueue(self, conn: Connection) -> None:
        if conn.pk in self.waiting:
            return
        loop = asyncio.get_running_loop()
        deadline = self.deadlines.setdefault(conn.pk, loop.time() + self.study.cfg.lobby_timeout_s)
        for pk, (other, _, _) in list(self.waiting.items()):
            if pk != conn.pk and self.study.is_live(other) and frozenset((pk, conn.pk)) not in self.failed:
                self.leave(other)
                self.study.spawn(self._start_pair(other, conn))
                return
        timer = loop.call_at(deadline, self._timeout, conn)
        self.waiting[conn.pk] = (conn, time.time(), timer)
        conn.push(json.dumps({"type": "lobby", "timeout_s": max(0.0, deadline - loop.time()),
                              "waiting": len(self.waiting)}))

    def leave(self, conn: Connection) -> None:
        entry = self.waiting.get(conn.pk)
        if entry is not None and entry[0] is conn:
            entry[2].cancel()
            del self.waiting[conn.pk]

    def _timeout(self, conn: Connection) -> None:
        if self.waiting.get(conn.pk, (None,))[0] is not conn:
            return
        del self.waiting[conn.pk]
        self.deadlines.pop(conn.pk, None)
        self.study.spawn(self._end_session(conn, "lobby_timeout"))

    async def _end_session(self, conn: Connection, reason: str) -> None:
        """The session ends early with the participant's code (lobby time-out, or a partner left
        under ``partner_left = "finish"``)."""
        st = self.study.store
        self.deadlines.pop(conn.pk, None)
        stage = await st.call(st.end_session, conn.pk, reason)
        conn.push(json.dumps({"type": "ended", "reason": reason, "message": ENDED_NOTES[reason],
                              "stage_index": stage}))

    async def _start_pair(self, first: Connection, second: Connection) -> None:
        """Open both rounds and start the game: the one who waited first plays chef 0, and the layout
        is the first of their plan's pair layouts that neither partner has played yet (see
        :func:`pair_layout`)."""
        study, cfg = self.study, self.study.cfg
        st, scheduler = study.store, study.scheduler
        ps = [await st.call(st.participant, None, None, c.pk) for c in (first, second)]
        stages = [current_stage(p) for p in ps]
        conns = [first, second]
        alive = [study.is_live(c) and s["kind"] == "pair" for c, (_, s) in zip(conns, stages, strict=True)]
        full = len(scheduler.games) >= cfg.max_games
        if not all(alive) or full:
            for c, ok in zip(conns, alive, strict=True):
                if ok and full:
                    c.push(SERVER_FULL)
                elif ok:
                    self.enqueue(c)
            return
        try:
            await self._open_pair(conns, ps, stages)
        except Exception as exc:  # noqa: BLE001 - any failure ends this pairing for both, never the lobby
            print(f"mesh study: a pair round could not start ({type(exc).__name__}: {exc})", file=sys.stderr)
            self.failed.add(frozenset(c.pk for c in conns))
            for c in conns:
                c.game = None
                if study.is_live(c):
                    c.push(PAIRING_FAILED)
                    self.enqueue(c)  # back to waiting, with the time-out it had

    async def _open_pair(self, conns: list[Connection], ps: list[dict], stages: list[tuple[int, dict]]) -> None:
        """Store both rounds and start the pair game (:meth:`_start_pair` handles a failure)."""
        study, cfg = self.study, self.study.cfg
        st, scheduler = study.store, study.scheduler
        played = await st.call(st.played_pair_layouts, [p["id"] for p in ps])
        layout = pair_layout(json.loads(ps[0]["plan"]), stages[0][1], *(played[p["id"]] for p in ps))
        sides = []
        for chef, (p, (i, stage)) in enumerate(zip(ps, stages, strict=True)):
            sides.append((p["id"], i, {"kind": "pair", "layout": layout, "agent": HUMAN, "label": "",
                                       "agent_index": 1 - chef, "round_index": stage.get("pair_index"),
                                       "layout_position": stage.get("layout_position"), "step_ms": cfg.step_ms,
                                       "run_id": study.run_id, "agent_hash": HUMAN}))
        try:
            ids = await st.call(st.start_pair, sides)
        except Conflict:
            for c in conns:
                c.push(ALREADY_PLAYED)
            return
        if not all(study.is_live(c) for c in conns):
            st.submit(st.abort_pair, ids)
            for c in conns:
                if study.is_live(c):
                    c.push(json.dumps({"type": "partner_left", "message": PARTNER_LEFT[cfg.partner_left]}))
                    self._after_partner_left(c)
            return
        try:
            game = PairGame(round_ids=ids, participant_ids=[p["id"] for p in ps],
                            stage_indexes=[i for i, _ in stages], layout=layout, n_steps=cfg.round_steps,
                            step_s=cfg.step_s, rules=cfg.rules, sends=[c.push for c in conns], clock=study.clock,
                            lockstep=cfg.lockstep, orders=orders_for(cfg, layout, None),
                            order_seed=cfg.agent_seed * 1_000_003 + ids[0])
        except Exception:
            st.submit(st.abort_pair, ids)  # both attempts kept
            raise
        for c in conns:
            self.deadlines.pop(c.pk, None)
        for chef, c in enumerate(conns):
            c.game = game.sides[chef]
            c.push(json.dumps({"type": "round", "kind": "pair", "stage_index": stages[chef][0], "label": "Partner",
                               "layout": layout_message(game.layout), "agent_index": 1 - chef,
                               "human_index": chef, "n_steps": cfg.round_steps, "step_ms": cfg.step_ms,
                               "starts_in_ms": cfg.pair_countdown_s * 1000, "partner": True,
                               "lockstep": cfg.lockstep, **({"sees_order": True} if game.seen_order(chef) else {})}))
            c.push(game.message(chef=chef))
        # a countdown (with chimes and the tab's title, in the page) before the first step: the
        # partner found may be waiting in another tab
        scheduler.add(game, cfg.pair_countdown_s)

    def partner_left(self, side: PairSide) -> None:
        """``side``'s participant left (closed the page, lost the connection, opened another tab, was
        reset): an unfinished game ends for both, and the partner is told and re-queued or finished."""
        game = side.game
        if game.finished:
            return
        self.study.scheduler.cancel(game)
        other = side.other
        conn = next((c for c in self.study.conns.values() if c.game is other), None)
        if conn is None:
            return
        conn.game = None
        conn.push(json.dumps({"type": "partner_left", "message": PARTNER_LEFT[self.study.cfg.partner_left]}))
        self._after_partner_left(conn)

    def _after_partner_left(self, conn: Connection) -> None:
        if self.study.cfg.partner_left == "finish":
            self.study.spawn(self._end_session(conn, "partner_left"))
        else:
            self.enqueue(conn)

    async def finish(self, game: PairGame) -> None:
        """Store a finished pair game (both rounds, one transaction) and tell both browsers."""
        st = self.study.store
        results = [game.result_for(i, self.study.cfg.min_key_presses) for i in (0, 1)]
        sides = list(zip(game.round_ids, game.participant_ids, game.stage_indexes, results, strict=True))
        rows = game.take_rows()
        try:
            new = await st.call(st.finish_pair, sides, rows)
        except Exception as exc:  # noqa: BLE001
            print(f"mesh study: could not store pair round {game.round_ids}: {exc}", file=sys.stderr)
            st.submit(st.abort_pair, game.round_ids, rows, [game.played(c) for c in game.controls])  # kept
            game.send(SAVE_FAILED)
            return
        for side, stage in zip(game.sides, new, strict=True):
            side.send(json.dumps({"type": "done", "kind": "pair", "soups": int(game.soups), "stage_index": stage}))
