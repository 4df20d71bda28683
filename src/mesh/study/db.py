"""Every operation on the study database, run on one writer thread (:class:`Store`).

All operations go through :class:`Store`, whose single worker thread serialises writes: step
batches queued before a round's completion are always written before the completion commits. The
tables and the opening of a database are in :mod:`mesh.study.schema`.
"""

from __future__ import annotations

import asyncio
import json
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import sqlalchemy as sa

from mesh.study.clock import WALL_CLOCK, Clock
from mesh.study.schema import (
    ADDED_COLUMNS,
    STEP_COLUMNS,
    answers,
    hash_token,
    open_engine,
    participants,
    rounds,
    server_runs,
    steps,
)


class Conflict(Exception):
    """A submission does not fit the participant's current stage."""


class Refused(Exception):
    """A new session is refused (the study is full); the message is for the participant."""


def _free_slot(held: set[int]) -> int:
    n = 0
    while n in held:
        n += 1
    return n


class Store:
    """Database operations; call them through :meth:`call` (async) or :meth:`submit` (a Future)."""

    def __init__(self, url: str, clock: Clock = WALL_CLOCK):
        self.url = url
        self.clock = clock  # every time written (simulated time in lockstep simulations)
        self.engine = open_engine(url)
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mesh-db")

    def submit(self, fn, *args: Any) -> Future:
        return self._pool.submit(fn, *args)

    async def call(self, fn, *args: Any):
        return await asyncio.wrap_future(self._pool.submit(fn, *args))

    def close(self) -> None:
        self._pool.shutdown(wait=True)
        self.engine.dispose()

    def record_run(self, mesh_version: str, config: dict, agent_hashes: dict,
                   layouts: dict[str, str] | None = None) -> int:
        """One row per server start: the mesh version, the whole config, the agents' artefact hashes
        and the text of every layout the config names."""
        with self.engine.begin() as c:
            res = c.execute(server_runs.insert().values(
                started_at=self.clock.now(), mesh_version=mesh_version, config=json.dumps(config, sort_keys=True),
                agent_hashes=json.dumps(agent_hashes, sort_keys=True),
                layouts=json.dumps(layouts or {}, sort_keys=True)))
            return int(res.inserted_primary_key[0])

    # -- participants ---------------------------------------------------------------------------
    def participant(self, pid: str | None = None, token: str | None = None, pk: int | None = None):
        q = sa.select(participants)
        if pk is not None:
            q = q.where(participants.c.id == pk)
        elif pid is not None:
            q = q.where(participants.c.pid == pid)
        elif token is not None:
            q = q.where(participants.c.token_hash == hash_token(token))
        else:
            return None
        with self.engine.connect() as c:
            row = c.execute(q).mappings().first()
        return dict(row) if row else None

    def release_stale(self, c: sa.Connection, timeout_s: float, hold_s: float | None = None) -> int:
        """Give back the slots of unfinished participants silent for ``timeout_s`` (``hold_s`` for one
        who has not given consent yet, stage 0); returns how many."""
        now = self.clock.now()
        stale = participants.c.last_seen < now - timeout_s
        if hold_s is not None:
            stale = stale | ((participants.c.stage == 0) & (participants.c.last_seen < now - hold_s))
        res = c.execute(participants.update().where(
            participants.c.completed.is_(False), participants.c.slot_released.is_(False), stale)
            .values(slot_released=True))
        return int(res.rowcount or 0)

    @staticmethod
    def _progressed_held(c: sa.Connection, but: int | None = None) -> int:
        """Held slots of participants past consent (or finished): what ``max_participants`` counts."""
        q = sa.select(sa.func.count()).select_from(participants).where(
            participants.c.slot_released.is_(False), (participants.c.stage > 0) | participants.c.completed)
        if but is not None:
            q = q.where(participants.c.id != but)
        return int(c.execute(q).scalar_one())

    def create_participant(self, pid: str, token: str, plan_fn, order_fn, code_fn, condition_fn, *,
                           timeout_s: float = 1800.0, cap: int = 0, study_id: str = "",
                           session_id: str = "", hold_s: float | None = None) -> dict:
        """Insert a participant in the lowest free counterbalancing slot; returns its row.

        A slot is held by a completed participant (unless the key-press rule flagged them) or by one
        seen within ``timeout_s`` (``hold_s`` before they give consent); the others' slots return to
        the pool first. ``cap`` (0: none) bounds the participants past consent: over it, Refused (a
        session that never gives consent does not count).
        """
        now = self.clock.now()
        with self.engine.begin() as c:
            self.release_stale(c, timeout_s, hold_s)
            held = {int(r[0]) for r in c.execute(sa.select(participants.c.number).where(
                participants.c.slot_released.is_(False)))}
            if cap and self._progressed_held(c) >= cap:
                raise Refused("the study is full at the moment; thank you for your interest.")
            slot = _free_slot(held)
            plan = plan_fn(slot)
            c.execute(participants.insert().values(
                pid=pid, token_hash=hash_token(token), number=slot, condition=json.dumps(condition_fn(slot)),
                plan=json.dumps(plan), condition_order=order_fn(plan), stage=0, completed=False, flagged=False,
                slot_released=False, withdrawn=False, completion_code=code_fn(), study_id=study_id,
                session_id=session_id, created_at=now, updated_at=now, last_seen=now))
        return self.participant(pid=pid)

    def confirm_slot(self, pk: int, plan_fn, order_fn, condition_fn, *, cap: int = 0) -> int:
        """After consent the participant holds a slot for good: theirs if still held, else the lowest
        free one (with its plan; nothing slot-specific has been played yet). Over ``cap``
        participants past consent: Refused. Returns the slot."""
        with self.engine.begin() as c:
            p = c.execute(sa.select(participants).where(participants.c.id == pk)).mappings().one()
            if cap and self._progressed_held(c, but=pk) >= cap:
                raise Refused("the study is full at the moment; thank you for your interest.")
            if not p["slot_released"] or p["withdrawn"]:
                return int(p["number"])
            held = {int(r[0]) for r in c.execute(sa.select(participants.c.number).where(
                participants.c.slot_released.is_(False), participants.c.id != pk))}
            slot = int(p["number"]) if int(p["number"]) not in held else _free_slot(held)
            plan = plan_fn(slot)
            c.execute(participants.update().where(participants.c.id == pk).values(
                number=slot, condition=json.dumps(condition_fn(slot)), plan=json.dumps(plan),
                condition_order=order_fn(plan), slot_released=False))
            return slot

    def touch(self, pk: int) -> None:
        """The participant was seen now; a slot given back while they were away is taken again if still free."""
        with self.engine.begin() as c:
            p = c.execute(sa.select(participants.c.number, participants.c.slot_released, participants.c.withdrawn,
                                    participants.c.completed, participants.c.flagged)
                          .where(participants.c.id == pk)).first()
            if p is None:
                return
            values: dict[str, Any] = {"last_seen": self.clock.now(pk)}
            if p.slot_released and not p.withdrawn and not (p.completed and p.flagged):
                taken = c.execute(sa.select(participants.c.id).where(
                    participants.c.number == p.number, participants.c.slot_released.is_(False),
                    participants.c.id != pk)).first()
                if taken is None:
                    values["slot_released"] = False
            c.execute(participants.update().where(participants.c.id == pk).values(**values))

    def set_token(self, pk: int, token: str) -> None:
        with self.engine.begin() as c:
            c.execute(participants.update().where(participants.c.id == pk).values(
                token_hash=hash_token(token), last_seen=self.clock.now(pk)))

    def unlock(self, pid: str) -> bool:
        """Let the next browser that opens ``pid`` take over the session (the old token stops working)."""
        with self.engine.begin() as c:
            res = c.execute(participants.update().where(participants.c.pid == pid).values(token_hash=""))
            return bool(res.rowcount)

    def reset(self, pid: str) -> bool:
        """Withdraw ``pid``'s record (kept under ``pid~reset<id>``, its slot freed) so ``pid`` can start anew."""
        with self.engine.begin() as c:
            p = c.execute(sa.select(participants.c.id).where(participants.c.pid == pid)).first()
            if p is None:
                return False
            c.execute(rounds.update().where(rounds.c.participant_id == p.id, rounds.c.status == "running")
                      .values(status="aborted"))
            c.execute(participants.update().where(participants.c.id == p.id).values(
                pid=f"{pid}~reset{p.id}", token_hash="", withdrawn=True, slot_released=True,
                updated_at=self.clock.now(p.id)))
            return True

    def submit_answer(self, pk: int, stage_index: int, kind: str, payload: dict) -> tuple[int, bool]:
        """Store an answer and advance the stage; (new stage, duplicate?). Raises Conflict."""
        with self.engine.begin() as c:
            p = c.execute(sa.select(participants).where(participants.c.id == pk)).mappings().one()
            dup = c.execute(sa.select(answers.c.id).where(answers.c.participant_id == pk,
                                                         answers.c.stage_index == stage_index)).first()
            if dup is not None:
                return int(p["stage"]), True
            if stage_index != p["stage"]:
                raise Conflict(f"stage {stage_index} is not the current stage {p['stage']}.")
            plan = json.loads(p["plan"])
            if plan[stage_index]["kind"] != kind:
                raise Conflict(f"stage {stage_index} is a {plan[stage_index]['kind']}, not a {kind}.")
            now = self.clock.now(pk)
            c.execute(answers.insert().values(participant_id=pk, stage_index=stage_index, kind=kind,
                                              payload=json.dumps(payload), created_at=now))
            new = stage_index + 1
            values = _advance(p, plan, new, now)
            c.execute(participants.update().where(participants.c.id == pk).values(**values))
        return new, False

    # -- rounds ---------------------------------------------------------------------------------
    def start_round(self, pk: int, stage_index: int, values: dict) -> int:
        """Mark earlier unfinished attempts of this stage aborted (their steps are kept) and open a new one."""
        with self.engine.begin() as c:
            return self._open_round(c, pk, stage_index, values)

    def _open_round(self, c: sa.Connection, pk: int, stage_index: int, values: dict) -> int:
        old = c.execute(sa.select(rounds.c.id, rounds.c.attempt, rounds.c.status).where(
            rounds.c.participant_id == pk, rounds.c.stage_index == stage_index)).all()
        if any(r.status == "done" for r in old):
            raise Conflict(f"stage {stage_index} was already played.")
        stale = [r.id for r in old if r.status == "running"]
        if stale:
            c.execute(rounds.update().where(rounds.c.id.in_(stale)).values(status="aborted"))
        attempt = max((r.attempt for r in old), default=-1) + 1
        now = self.clock.now(pk)
        res = c.execute(rounds.insert().values(participant_id=pk, stage_index=stage_index, attempt=attempt,
                                               status="running", started_at=now, **values))
        c.execute(participants.update().where(participants.c.id == pk).values(last_seen=now))
        return int(res.inserted_primary_key[0])

    def start_pair(self, sides: list[tuple[int, int, dict]]) -> list[int]:
        """Open the rounds of both partners of a human-human game, ``sides`` = [(participant, stage,
        values)] for chef 0 and chef 1, in one transaction; returns their round ids (Conflict if
        either stage was already played). Chef 0's round records the steps."""
        with self.engine.begin() as c:
            ids = [self._open_round(c, pk, stage, values) for pk, stage, values in sides]
            for rid, (other, _, _) in zip(ids, sides[::-1], strict=True):
                c.execute(rounds.update().where(rounds.c.id == rid).values(partner_id=other, pair_round_id=ids[0]))
            return ids

    def insert_steps(self, rows: list[dict], summaries: list[tuple[int, dict]] | None = None) -> None:
        """Step rows, and (round id, summary so far) of running rounds, in one transaction: a round
        a crash interrupts keeps the summary of its last flush (n_steps, soups, key presses, focus
        losses, final state; ``finished_at`` is that flush's time)."""
        if not rows and not summaries:
            return
        with self.engine.begin() as c:
            if rows:
                self._insert_steps(c, rows)
            now = self.clock.now()
            for rid, summary in summaries or []:
                c.execute(rounds.update().where(rounds.c.id == rid, rounds.c.status == "running")
                          .values(finished_at=now, **summary))

    def _insert_steps(self, c: sa.Connection, rows: list[dict]) -> None:
        """Bulk insert through the driver's executemany (half the cost of Core's for SQLite)."""
        marks = {"qmark": "?", "format": "%s", "pyformat": "%s", "numeric": None, "named": None}
        mark = marks.get(self.engine.dialect.paramstyle)
        if mark is None:
            c.execute(steps.insert(), rows)
            return
        sql = f"INSERT INTO steps ({', '.join(STEP_COLUMNS)}) VALUES ({', '.join([mark] * len(STEP_COLUMNS))})"
        # an added column (ADDED_COLUMNS: nullable) may be absent from a row written without it
        optional = set(ADDED_COLUMNS["steps"])
        c.exec_driver_sql(sql, [tuple(r.get(k) if k in optional else r[k] for k in STEP_COLUMNS) for r in rows])

    def abort_round(self, round_id: int, rows: list[dict] | None = None, extra: dict | None = None) -> None:
        """An interrupted attempt: its last steps are written and it is kept, marked aborted."""
        with self.engine.begin() as c:
            if rows:
                self._insert_steps(c, rows)
            c.execute(rounds.update().where(rounds.c.id == round_id, rounds.c.status == "running")
                      .values(status="aborted", finished_at=self.clock.now(), **(extra or {})))

    def played_pair_layouts(self, pks: list[int]) -> dict[int, set[str]]:
        """The layouts each participant of ``pks`` has finished a human-human round on."""
        with self.engine.connect() as c:
            rows = c.execute(sa.select(rounds.c.participant_id, rounds.c.layout).where(
                rounds.c.participant_id.in_(pks), rounds.c.kind == "pair", rounds.c.status == "done")).all()
        out: dict[int, set[str]] = {pk: set() for pk in pks}
        for pk, layout in rows:
            out[int(pk)].add(str(layout))
        return out

    def abort_pair(self, round_ids: list[int], rows: list[dict] | None = None,
                   extras: list[dict] | None = None) -> None:
        """An interrupted human-human game: its last steps are written and both rounds kept, aborted."""
        with self.engine.begin() as c:
            if rows:
                self._insert_steps(c, rows)
            for rid, extra in zip(round_ids, extras or [{}] * len(round_ids), strict=True):
                c.execute(rounds.update().where(rounds.c.id == rid, rounds.c.status == "running")
                          .values(status="aborted", finished_at=self.clock.now(), **extra))

    def finish_pair(self, sides: list[tuple[int, int, int, dict]], rows: list[dict]) -> list[int]:
        """A finished human-human game: the last steps, both rounds' results and both participants'
        advance, in one transaction; ``sides`` = [(round id, participant, stage, result)]. Returns
        the participants' new stages."""
        with self.engine.begin() as c:
            if rows:
                self._insert_steps(c, rows)
            return [self._finish_round(c, rid, pk, stage, result) for rid, pk, stage, result in sides]

    def end_session(self, pk: int, reason: str) -> int:
        """End a participant's session early (their last, "done" stage, with their code); returns it."""
        with self.engine.begin() as c:
            p = c.execute(sa.select(participants).where(participants.c.id == pk)).mappings().one()
            plan = json.loads(p["plan"])
            now = self.clock.now(pk)
            values = _advance(p, plan, len(plan) - 1, now)
            c.execute(participants.update().where(participants.c.id == pk).values(ended=reason, **values))
            return len(plan) - 1

    def finish_round(self, round_id: int, pk: int, stage_index: int, rows: list[dict], result: dict) -> int:
        """Write the last steps, the result, and advance the participant, in one transaction."""
        with self.engine.begin() as c:
            if rows:
                self._insert_steps(c, rows)
            return self._finish_round(c, round_id, pk, stage_index, result)

    def _finish_round(self, c: sa.Connection, round_id: int, pk: int, stage_index: int, result: dict) -> int:
        now = self.clock.now(pk)
        c.execute(rounds.update().where(rounds.c.id == round_id).values(
            status="done", finished_at=now, **result))
        p = c.execute(sa.select(participants).where(participants.c.id == pk)).mappings().one()
        values: dict[str, Any] = {"updated_at": now, "last_seen": now}
        if result.get("flagged"):
            values["flagged"] = True
        if p["stage"] == stage_index:
            values.update(_advance(p, json.loads(p["plan"]), stage_index + 1, now))
        if values.get("completed") and (p["flagged"] or values.get("flagged")):
            # a completion the key-press rule excludes frees its slot: the next newcomer refills it
            values["slot_released"] = True
        c.execute(participants.update().where(participants.c.id == pk).values(**values))
        return int(values.get("stage", p["stage"]))

    def recover(self) -> int:
        """After a crash: mark rounds left running aborted (their stored steps, and the summary of their
        last flush, are kept); returns how many."""
        with self.engine.begin() as c:
            res = c.execute(rounds.update().where(rounds.c.status == "running").values(status="aborted"))
        return int(res.rowcount or 0)

    # -- researcher view ------------------------------------------------------------------------
    def progress(self) -> dict:
        with self.engine.connect() as c:
            ps = [dict(r) for r in c.execute(sa.select(
                participants.c.id, participants.c.pid, participants.c.number, participants.c.stage,
                participants.c.plan, participants.c.completed, participants.c.flagged,
                participants.c.completion_code, participants.c.slot_released, participants.c.withdrawn,
                participants.c.study_id, participants.c.session_id, participants.c.created_at,
                participants.c.last_seen, participants.c.completed_at).order_by(participants.c.id)).mappings()]
            done = dict(c.execute(sa.select(rounds.c.participant_id, sa.func.count()).where(
                rounds.c.status == "done", rounds.c.kind.in_(("round", "pair"))).group_by(rounds.c.participant_id)).all())
            aborted = dict(c.execute(sa.select(rounds.c.participant_id, sa.func.count()).where(
                rounds.c.status == "aborted").group_by(rounds.c.participant_id)).all())
            n_steps = c.execute(sa.select(sa.func.count()).select_from(steps)).scalar_one()
        plans = {}
        for p in ps:
            plan = json.loads(p.pop("plan"))
            plans[p["id"]] = plan
            p["n_stages"] = len(plan)
            p["stage_kind"] = plan[min(p["stage"], len(plan) - 1)]["kind"]
            p["rounds_done"] = int(done.get(p["id"], 0))
            p["aborted_attempts"] = int(aborted.get(p["id"], 0))
            p["rounds_total"] = sum(1 for s in plan if s["kind"] in ("round", "pair"))
        return {"participants": ps, "n_participants": len(ps),
                "n_completed": sum(bool(p["completed"]) for p in ps),
                "n_active": sum(not p["completed"] and not p["slot_released"] for p in ps),
                "n_flagged": sum(bool(p["flagged"]) for p in ps),
                "rounds_done": sum(p["rounds_done"] for p in ps), "steps": int(n_steps),
                "_plans": plans}


def _advance(p: dict, plan: list[dict], new: int, now: float) -> dict:
    """Participant columns after moving to stage ``new`` (completed when it is the last stage)."""
    done = plan[min(new, len(plan) - 1)]["kind"] == "done"
    values: dict[str, Any] = {"stage": new, "updated_at": now, "last_seen": now,
                              "completed": bool(p["completed"] or done)}
    if done and not p["completed"]:
        values["completed_at"] = now
    return values
