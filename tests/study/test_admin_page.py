"""The researcher page says what its counts mean: no balance verdict before anyone finished, the
number of participants behind every verdict, and a finished participant's stage counted from 1
(``done (n/n)``, as many stages as the plan has)."""

from __future__ import annotations

import re

import httpx
from study_helpers import ADMIN, run_bot

from mesh.study.admin import balance_mark, stage_text


def test_balance_mark_and_stage_text():
    assert balance_mark({"a": 0, "b": 0}, 0) == "no participants yet"
    assert balance_mark({"a": 1, "b": 1}, 2) == "balanced"
    assert balance_mark({"a": 1, "b": 0}, 1) == "not balanced yet: min 0, max 1"
    assert stage_text({"stage_kind": "done", "stage": 30, "n_stages": 31}) == "done (31/31)"
    assert stage_text({"stage_kind": "consent", "stage": 0, "n_stages": 31}) == "consent (1/31)"


def _admin_page(base: str) -> str:
    researcher = httpx.Client(base_url=base, follow_redirects=True)
    assert researcher.post("/admin/login", data={"token": ADMIN}).status_code == 200
    return researcher.get("/admin").text


def test_the_admin_page_before_and_after_a_finished_participant(make_server):
    srv = make_server()
    auth = {"Authorization": f"Bearer {ADMIN}"}
    page = _admin_page(srv.base)
    assert "No participant has finished yet." in page and "No participant holds a slot yet." in page
    assert ">balanced<" not in page
    prog = httpx.get(srv.base + "/admin/progress.json", headers=auth).json()
    assert prog["balance_n"] == {"completed": 0, "held": 0}
    assert set(prog["balance_marks"]["completed"].values()) == {"no participants yet"}

    res = run_bot(srv.base, "admin-1")
    assert res.completed, res.error
    prog = httpx.get(srv.base + "/admin/progress.json", headers=auth).json()
    (p,) = prog["participants"]
    assert p["rounds_done"] == p["rounds_total"] == 4
    page = _admin_page(srv.base)
    row = re.search(r"<tr><td>admin-1</td>.*?</tr>", page).group(0)
    assert f"<td>done ({p['n_stages']}/{p['n_stages']})</td>" in row and "<td>4/4</td>" in row
    assert "Counterbalancing: completed participants: 1 participant</h2>" in page
    # one participant cannot balance which agent comes first: the page says so with the counts
    assert "not balanced yet: min 0, max 1" in page
    assert prog["balance_marks"]["completed"]["agent_index"] == "balanced"  # each agent at the one AI position twice
    assert prog["balance_marks"]["completed"]["first_in_layout"] == "not balanced yet: min 0, max 1"
