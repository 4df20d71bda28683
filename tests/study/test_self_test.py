"""The self-test of docs/study.md, as written there: a server with the settings of the checklist's
step 2 (``require_pid = true``, the completion code, the redirect, ``test_pids``), a participant from
step 6's Prolific-style link (``?PROLIFIC_PID=test1&STUDY_ID=s&SESSION_ID=x``) all the way to the
redirect, then reset on the admin page and kept in the export, marked withdrawn."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import httpx
from study_helpers import ADMIN, FAST, run_bot

from mesh.study.bot import Bot
from mesh.study.export import load_tidy

DOC = Path(__file__).resolve().parents[2] / "docs" / "study.md"


def _doc_steps() -> tuple[dict, dict]:
    """Step 2's study.toml settings and step 6's link query, read from docs/study.md."""
    text = DOC.read_text(encoding="utf-8")
    step2 = text[text.index("2. **Write `study.toml`.**"):text.index("3. **Check the counterbalancing**")]
    toml = re.search(r"```toml\n(.*?)```", step2, re.S).group(1)
    settings = tomllib.loads("\n".join(line.strip() for line in toml.splitlines()))
    step6 = text[text.index("6. **Try it yourself**"):text.index("7. **On Prolific**")]
    link = re.search(r"`(https://your\.host/\?[^`]+)`", step6).group(1)
    return settings, {k: v[0] for k, v in parse_qs(urlsplit(link).query).items()}


class LinkBot(Bot):
    """A participant who opened the link: its STUDY_ID and SESSION_ID go with the session request, as
    the page sends them; the done stage is kept."""

    def __init__(self, base: str, query: dict, **kw):
        super().__init__(base, query["PROLIFIC_PID"], **kw)
        self.query = query
        self.done_stage: dict = {}

    async def _post(self, client, path, body):  # noqa: ANN001
        if path == "/api/session":
            body = {**body, "study_id": self.query["STUDY_ID"], "session_id": self.query["SESSION_ID"]}
        out = await super()._post(client, path, body)
        if out.get("stage", {}).get("kind") == "done":
            self.done_stage = out["stage"]
        return out


def test_the_documented_self_test_works_as_written(make_server):
    import asyncio

    settings, query = _doc_steps()
    assert settings["require_pid"] is True and query["PROLIFIC_PID"] == "test1"
    assert settings.pop("admin_token") == ""  # $MESH_STUDY_ADMIN_TOKEN instead (the server gets ADMIN there)
    # the doc's settings; only the study's length is shortened (and the admin token comes from the
    # environment, as step 2 says)
    srv = make_server(**settings, **{k: FAST[k] for k in ("step_ms", "round_s", "tutorial_s", "flush_s")},
                      layouts=["cramped_room"], agents=["greedy", "random"])
    other = httpx.post(srv.base + "/api/session", json={"pid": "test2"})  # not a test id: still refused
    assert other.status_code == 400 and "not a Prolific id" in other.json()["error"]
    assert other.json()["retry"] is False
    bot = LinkBot(srv.base, query, label_agents={"A": "greedy", "B": "random"})
    res = asyncio.run(bot.run())
    assert res.completed, res.error
    code = settings["completion_code"]
    assert res.code == code
    assert bot.done_stage["redirect"] == settings["redirect_url"].replace("{code}", code)
    # step 6: reset test1 on the admin page; it stays in the export, marked withdrawn
    r = httpx.post(srv.base + "/admin/reset", json={"pid": "test1"}, headers={"Authorization": f"Bearer {ADMIN}"})
    assert r.status_code == 200 and r.json()["ok"]
    parts = load_tidy(srv.db_url)["participants"]
    (row,) = parts.to_dict("records")
    assert row["participant"].startswith("test1~reset") and row["withdrawn"] and row["completed"]
    assert (row["study_id"], row["session_id"]) == (query["STUDY_ID"], query["SESSION_ID"])
    again = run_bot(srv.base, "test1", max_stages=1)  # the id is free again for another try
    assert not again.error, again.error
