"""The participant's HTTP routes: the page and its files, ``/api/session``, ``/api/state``,
``/api/submit`` (consent, questionnaires, preferences), ``/api/config`` and ``/healthz``."""

from __future__ import annotations

import hmac
import json
import re
import secrets
from typing import Any

from starlette.requests import Request
from starlette.responses import PlainTextResponse, Response

from mesh.study.config import StudyConfig, new_token
from mesh.study.db import Conflict, Refused
from mesh.study.design import condition_for, condition_order, plan_for
from mesh.study.game import engine_for
from mesh.study.lobby import ENDED_NOTES
from mesh.study.protocol import encode_state, layout_message
from mesh.study.schema import hash_token
from mesh.study.state import StudyState
from mesh.study.web import PID_RE, SECURITY_HEADERS, BadRequest, bearer_token, json_response, read_json

ARROWS = ("ArrowUp", "ArrowDown", "ArrowRight", "ArrowLeft")
PROLIFIC_PID_RE = re.compile(r"[0-9a-fA-F]{24}")  # Prolific's participant ids
NOT_PROLIFIC = ("This link's participant id is not a Prolific id. Please open the study from the link on "
                "Prolific.")
BAD_PID = ("This link's participant id cannot be used: it may hold only letters, digits, dots, dashes and "
           "underscores, at most 64 of them. Please open the study from the link you were given.")
BAD_LINK = "This link is damaged ({what} is not valid). Please open the study from the link you were given."
BAD_TOKEN = "This browser's saved session cannot be read. Please open the study link in a new private window."
NO_PID = ("Please open this study from the link on the recruiting platform (the link carries your "
          "participant id).")
NOT_INVITED = "This participant id is not on the list of invited participants."
BUSY = "Many people are starting right now; please try again in a minute."
IN_USE = ("This participant id is already in use in another browser or on another device. Please continue "
          "there, or ask the researcher to unlock it.")


class ParticipantRoutes:
    """The handlers a participant's browser calls (and the bots of ``mesh study simulate``)."""

    def __init__(self, study: StudyState):
        self.study = study
        self._initial: dict[str, dict] = {}

    # -- sessions and stages --------------------------------------------------------------------
    def _code(self) -> str:
        return self.study.cfg.completion_code or secrets.token_hex(4).upper()

    async def auth(self, request: Request) -> dict:
        """The participant of the request's bearer token (else 401)."""
        token = bearer_token(request)
        if not token or len(token) > 100:
            raise BadRequest(401, "missing or invalid session token")
        st = self.study.store
        p = await st.call(st.participant, None, token)
        if p is None:
            raise BadRequest(401, "missing or invalid session token")
        return p

    def _initial_state(self, layout: str) -> dict:
        if layout not in self._initial:
            eng = engine_for(layout, self.study.cfg.rules)
            self._initial[layout] = {"layout": layout_message(eng.layout), "state": encode_state(eng.reset(1))}
        return self._initial[layout]

    def _public_stage(self, plan: list[dict], i: int, p: dict) -> dict:
        st = plan[i]
        cfg = self.study.cfg
        out: dict[str, Any] = {"kind": st["kind"]}
        if st["kind"] == "pair":
            out.update(label="", pair_index=st["pair_index"], seconds=cfg.round_s, human_index=None,
                       lobby_timeout_s=cfg.lobby_timeout_s, **self._initial_state(st["layout"]))
        elif st["kind"] in ("round", "tutorial"):
            ai = int(st.get("agent_index", cfg.agent_index))
            out.update(label=st.get("label", ""), round_index=st.get("round_index"),
                       seconds=(cfg.round_s if st["kind"] == "round" else cfg.tutorial_s),
                       human_index=1 - ai, **self._initial_state(st["layout"]))
        elif st["kind"] == "likert":
            out.update(label=st["label"], items=[q.replace("{label}", st["label"]) for q in cfg.likert])
        elif st["kind"] == "preference":
            out.update(question=cfg.preference_question, options=[o["label"] for o in st["options"]])
        elif st["kind"] == "consent":
            out.update(text=cfg.consent_text)
        elif st["kind"] == "instructions":
            out.update(text=cfg.instructions_text)
        elif st["kind"] == "demographics":
            out.update(gender_options=list(cfg.gender_options), min_age=cfg.min_age, max_age=cfg.max_age)
        elif st["kind"] == "check":
            out.update(min_width=cfg.min_screen_width)
        elif st["kind"] == "done":
            code = p["completion_code"]
            url = cfg.redirect_url.replace("{code}", code).replace("{pid}", p["pid"])
            out.update(code=code, redirect=url, debrief=cfg.debrief_text, ended=ENDED_NOTES.get(p.get("ended") or "", ""))
        return out

    def state_payload(self, p: dict) -> dict:
        """What the page is told about the participant's place in the study."""
        plan = json.loads(p["plan"])
        i = min(int(p["stage"]), len(plan) - 1)
        n_rounds = sum(1 for s in plan if s["kind"] in ("round", "pair"))
        done_rounds = sum(1 for s in plan[:i] if s["kind"] in ("round", "pair"))
        return {"pid": p["pid"], "stage_index": i, "n_stages": len(plan), "stage": self._public_stage(plan, i, p),
                "rounds_done": done_rounds, "rounds_total": n_rounds, "title": self.study.cfg.title,
                "step_ms": self.study.cfg.step_ms}

    async def session(self, request: Request) -> Response:
        data = await read_json(request)
        cfg = self.study.cfg
        pid, token = data.get("pid"), data.get("token")
        if pid is not None and (not isinstance(pid, str) or not PID_RE.match(pid)):
            raise BadRequest(400, BAD_PID, retry=False)
        if (pid and cfg.require_pid and cfg.pid_format == "prolific" and not PROLIFIC_PID_RE.fullmatch(pid)
                and pid not in cfg.test_pids):
            raise BadRequest(400, NOT_PROLIFIC, retry=False)
        if token is not None and (not isinstance(token, str) or len(token) > 100):
            raise BadRequest(400, BAD_TOKEN, retry=False)
        ids = {}
        for key in ("study_id", "session_id"):
            v = data.get(key) or ""
            if not isinstance(v, str) or (v and not PID_RE.match(v)):
                raise BadRequest(400, BAD_LINK.format(what=key.upper()), retry=False)
            ids[key] = v
        st = self.study.store
        p = None
        client = request.client.host if request.client else ""
        if pid:
            p = await st.call(st.participant, pid)
            if not (p is not None and token and hmac.compare_digest(p["token_hash"], hash_token(token))):
                # no session of this id in this browser: a new session, a take-over or an id in use
                # all spend the client's budget first, so ids cannot be probed faster than sessions start
                self._spend(client)
            if p is not None and p["token_hash"] == "":
                token = new_token()  # unlocked by the researcher: this browser takes the session over
                await st.call(st.set_token, p["id"], token)
            elif p is not None and not (token and hmac.compare_digest(p["token_hash"], hash_token(token))):
                raise BadRequest(403, IN_USE)
        elif token:
            p = await st.call(st.participant, None, token)
            if p is None:
                self._spend(client)
        else:
            self._spend(client)
        if p is None:
            p = await self._new_participant(pid, ids)
            token = p.pop("_token")
        else:
            self.study.touch(p["id"])
        return json_response({"token": token, **self.state_payload(p)})

    def _spend(self, client: str) -> None:
        """One new session of ``client`` (an IP address): over its own budget, 429."""
        if not self.study.client_sessions.take(client):
            raise BadRequest(429, BUSY)

    async def _new_participant(self, pid: str | None, ids: dict) -> dict:
        study, cfg = self.study, self.study.cfg
        if cfg.require_pid and not pid:
            raise BadRequest(400, NO_PID, retry=False)
        if study.allowed is not None and pid not in study.allowed and pid not in cfg.test_pids:
            raise BadRequest(403, NOT_INVITED, retry=False)
        if not study.new_sessions.take():
            raise BadRequest(429, BUSY)
        token = new_token()
        pid = pid or "p-" + secrets.token_hex(6)
        st = study.store
        try:
            p = await st.call(lambda: st.create_participant(
                pid, token, lambda n: plan_for(cfg, n), condition_order, self._code,
                lambda n: condition_for(cfg, n), timeout_s=cfg.slot_timeout_min * 60.0, cap=cfg.max_participants,
                study_id=ids["study_id"], session_id=ids["session_id"], hold_s=cfg.consent_hold_min * 60.0))
        except Refused as exc:
            raise BadRequest(503, str(exc)[0].upper() + str(exc)[1:], retry=False) from None
        except Exception:  # noqa: BLE001 - a racing duplicate pid
            raise BadRequest(403, IN_USE) from None
        p["_token"] = token
        return p

    async def state(self, request: Request) -> Response:
        p = await self.auth(request)
        self.study.touch(p["id"])
        return json_response(self.state_payload(p))

    async def submit(self, request: Request) -> Response:
        p = await self.auth(request)
        data = await read_json(request)
        idx, kind, answer = data.get("stage_index"), data.get("kind"), data.get("answer", {})
        if not isinstance(idx, int) or isinstance(idx, bool) or not isinstance(kind, str) or not isinstance(answer, dict):
            raise BadRequest(400, "a submission needs stage_index (int), kind (str) and answer (object)")
        plan = json.loads(p["plan"])
        if not 0 <= idx < len(plan):
            raise BadRequest(409, "no such stage")
        cfg = self.study.cfg
        payload = validate_answer(cfg, plan[idx], kind, answer)
        st = self.study.store
        if kind == "consent":  # from now on the participant holds a slot for good (and counts for the cap)
            try:
                await st.call(lambda: st.confirm_slot(p["id"], lambda n: plan_for(cfg, n), condition_order,
                                                      lambda n: condition_for(cfg, n), cap=cfg.max_participants))
            except Refused as exc:
                raise BadRequest(503, str(exc)[0].upper() + str(exc)[1:], retry=False) from None
        try:
            _, dup = await st.call(st.submit_answer, p["id"], idx, kind, payload)
        except Conflict as exc:
            raise BadRequest(409, str(exc)) from None
        p = await st.call(st.participant, None, None, p["id"])
        return json_response({"ok": True, "duplicate": dup, **self.state_payload(p)})

    # -- pages ----------------------------------------------------------------------------------
    async def index(self, request: Request) -> Response:
        body, ctype = self.study.static["index.html"]
        return Response(body, media_type=ctype, headers=SECURITY_HEADERS)

    async def static_file(self, request: Request) -> Response:
        entry = self.study.static.get(request.path_params.get("name", ""))
        if entry is None:
            return PlainTextResponse("not found", status_code=404)
        return Response(entry[0], media_type=entry[1], headers=SECURITY_HEADERS)

    async def healthz(self, request: Request) -> Response:
        return PlainTextResponse("ok")

    async def public_config(self, request: Request) -> Response:
        cfg = self.study.cfg
        return json_response({"title": cfg.title, "pid_params": list(cfg.pid_params), "device_check": cfg.device_check})


def validate_answer(cfg: StudyConfig, stage: dict, kind: str, answer: dict) -> dict:
    """The stored form of a submission to ``stage`` (a BadRequest when it does not fit)."""
    if kind != stage["kind"]:
        raise BadRequest(409, f"this stage is a {stage['kind']}, not a {kind}")
    if kind == "consent":
        if answer.get("agree") is not True:
            raise BadRequest(400, "consent needs agree: true")
        return {"agree": True}
    if kind == "instructions":
        return {"ok": True}
    if kind == "demographics":
        age, gender = answer.get("age"), answer.get("gender")
        if not isinstance(age, int) or isinstance(age, bool) or not cfg.min_age <= age <= cfg.max_age:
            raise BadRequest(400, f"age must be a whole number from {cfg.min_age} to {cfg.max_age}")
        if gender not in cfg.gender_options:
            raise BadRequest(400, f"gender must be one of {list(cfg.gender_options)}")
        return {"age": age, "gender": gender}
    if kind == "check":
        keys, width, height, touch = answer.get("keys"), answer.get("width"), answer.get("height"), answer.get("touch")
        if not isinstance(keys, list) or not set(ARROWS) <= {k for k in keys if isinstance(k, str)}:
            raise BadRequest(400, "the keyboard check needs all four arrow keys pressed")
        if (not isinstance(width, int) or isinstance(width, bool) or not isinstance(height, int)
                or isinstance(height, bool) or width < cfg.min_screen_width or not isinstance(touch, bool)):
            raise BadRequest(400, f"the window must be at least {cfg.min_screen_width} pixels wide")
        ua = answer.get("ua", "")
        return {"keys": sorted(set(ARROWS)), "width": width, "height": height, "touch": touch,
                "ua": ua[:300] if isinstance(ua, str) else ""}
    if kind == "likert":
        q = answer.get("q")
        if (not isinstance(q, list) or len(q) != 4
                or not all(isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 5 for v in q)):
            raise BadRequest(400, "likert answers are four integers 1 to 5")
        return {"q": q, "layout": stage["layout"], "agent": stage["agent"], "round_index": stage["round_index"],
                "label": stage["label"]}
    if kind == "preference":
        label = answer.get("choice")
        by_label = {o["label"]: o["agent"] for o in stage["options"]}
        if label not in by_label:
            raise BadRequest(400, f"choice must be one of {sorted(by_label)}")
        return {"choice": by_label[label], "label": label, "layout": stage["layout"]}
    raise BadRequest(409, f"a {kind} stage takes no submission")
