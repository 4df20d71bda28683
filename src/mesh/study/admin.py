"""The researcher view (``/admin``): progress, participants, counterbalancing counts, unlock/reset."""

from __future__ import annotations

import html
import time


def _when(ts: float | None) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(ts)) if ts else ""


def _status(p: dict) -> str:
    if p["withdrawn"]:
        return "reset"
    if p["completed"]:
        return "completed"
    return "abandoned (slot returned)" if p["slot_released"] else "in progress"


def stage_text(p: dict) -> str:
    """The participant's stage as the page shows it: its kind and its place, counted from 1
    (``done (31/31)`` for a participant who finished a 31-stage plan)."""
    return f"{p['stage_kind']} ({min(int(p['stage']), p['n_stages'] - 1) + 1}/{p['n_stages']})"


def balance_mark(cells: dict[str, int], n: int) -> str:
    """What a family of counterbalancing cells says over ``n`` participants: nothing to judge yet,
    ``balanced`` (every cell counted equally often) or the smallest and largest count."""
    if n == 0:
        return "no participants yet"
    vals = set(cells.values())
    return "balanced" if len(vals) <= 1 else f"not balanced yet: min {min(vals)}, max {max(vals)}"


def _balance_table(counts: dict[str, dict[str, int]], title: str, n: int, block: int, empty: str) -> str:
    names = {"first_in_layout": "agent first in layout", "round_agent": "round index x agent",
             "layout_position": "layout x serial position", "label_agent": "label x agent",
             "agent_index": "AI chef position x agent"}
    head = f"<h2>{title}: {n} participant{'' if n == 1 else 's'}</h2>"
    if n == 0:
        return f"{head}<p class='balance-empty'>{html.escape(empty)}</p>"
    rows = []
    for fam, cells in counts.items():
        mark = balance_mark(cells, n)
        body = ", ".join(f"{html.escape(k.replace('|', ' / '))}: {v}" for k, v in cells.items())
        rows.append(f"<tr><td>{names.get(fam, fam)}</td><td class='{'ok' if mark == 'balanced' else 'off'}'>{mark}</td>"
                    f"<td class='cells'>{body}</td></tr>")
    note = (f"<p class='hint'>Every cell is balanced once the participants fill whole blocks of {block}; "
            f"{n % block or block} of the current block of {block} so far.</p>")
    return (f"{head}{note}<table class='balance'><tr><th>cells</th><th></th><th>counts</th></tr>"
            f"{''.join(rows)}</table>")


def login_html(message: str = "") -> str:
    """The researcher's login form: the admin token is posted once, never put in a URL."""
    note = f"<p id='note' class='hint'>{html.escape(message)}</p>" if message else ""
    return ("<!doctype html><html><head><meta charset='utf-8'><title>MESH study: researcher login</title>"
            "<link rel='stylesheet' href='/static/style.css'></head><body class='admin'>"
            f"<h1>Researcher login</h1>{note}"
            "<form id='login' method='post' action='/admin/login'>"
            "<label>Admin token: <input type='password' name='token' id='token' autocomplete='current-password'"
            " required></label> <button type='submit'>Log in</button></form></body></html>")


def admin_html(prog: dict, scheduler, csrf: str, note: str = "") -> str:  # noqa: ANN001
    """The researcher page (every value escaped; its forms post the session's CSRF token)."""
    guard = f"<input type='hidden' name='csrf' value='{html.escape(csrf)}'>"
    rows = []
    for p in prog["participants"]:
        pid = html.escape(p["pid"])
        actions = "" if p["withdrawn"] else (
            f"<form method='post' action='/admin/unlock'>{guard}<input type='hidden' name='pid' value='{pid}'>"
            f"<button type='submit'>unlock</button></form>"
            f"<form method='post' action='/admin/reset'>{guard}<input type='hidden' name='pid' value='{pid}'>"
            f"<button type='submit'>reset</button></form>")
        rows.append(
            f"<tr><td>{pid}</td><td>{p['number']}</td><td>{html.escape(_status(p))}</td>"
            f"<td>{html.escape(stage_text(p))}</td>"
            f"<td>{p['rounds_done']}/{p['rounds_total']}</td><td>{p['aborted_attempts']}</td>"
            f"<td>{'flagged' if p['flagged'] else ''}</td><td>{html.escape(p['completion_code'])}</td>"
            f"<td>{html.escape(p['study_id'])}</td><td>{html.escape(p['session_id'])}</td>"
            f"<td>{_when(p['created_at'])}</td><td>{_when(p['last_seen'])}</td><td>{_when(p['completed_at'])}</td>"
            f"<td class='actions'>{actions}</td></tr>")
    m = scheduler.metrics.summary()
    note_html = f"<p id='note' class='hint'>{html.escape(note)}</p>" if note else ""
    return (
        "<!doctype html><html><head><meta charset='utf-8'><title>MESH study: progress</title>"
        "<link rel='stylesheet' href='/static/style.css'></head><body class='admin'>"
        f"<h1>Study progress</h1><form id='logout' method='post' action='/admin/logout'>{guard}"
        "<button type='submit'>Log out</button></form>"
        f"{note_html}"
        f"<p id='summary'>participants: <b>{prog['n_participants']}</b>, completed: <b>{prog['n_completed']}</b>, "
        f"in progress: <b>{prog['n_active']}</b>, "
        f"excluded (fewer key presses than required): <b>{prog['n_flagged']}</b>, rounds done: "
        f"<b>{prog['rounds_done']}</b>, steps stored: {prog['steps']}, live games: {len(scheduler.games)}, "
        f"p99 tick lateness: {m.get('p99_ms', 0):.1f} ms; counterbalancing block: {prog['block_size']} participants</p>"
        "<p><a id='export' href='/admin/export.zip'>Download the export (zip)</a></p>"
        + _balance_table(prog["balance"]["completed"], "Counterbalancing: completed participants",
                         prog["balance_n"]["completed"], prog["block_size"], "No participant has finished yet.")
        + _balance_table(prog["balance"]["held"], "Counterbalancing: completed and in progress",
                         prog["balance_n"]["held"], prog["block_size"], "No participant holds a slot yet.")
        + "<h2>Participants</h2><p>Unlock lets the next browser that opens the participant's link take the "
          "session over (where they left off); reset withdraws the record (kept in the export, marked) "
          "and frees the id and its counterbalancing slot for a fresh start.</p>"
          "<table id='participants'><tr><th>participant</th><th>slot</th><th>status</th><th>stage</th>"
          "<th>rounds</th><th>aborted attempts</th><th>exclusion</th><th>completion code</th><th>STUDY_ID</th>"
          "<th>SESSION_ID</th><th>started (UTC)</th><th>last seen</th><th>completed</th><th></th></tr>"
        + "".join(rows) + "</table></body></html>")
