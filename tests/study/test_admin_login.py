"""The researcher's login: the admin token is posted once by a form and never appears in a URL (in
real Chromium: not in the history, any request or the page's links); a session cookie (HttpOnly,
SameSite=Strict) and CSRF tokens carry the rest; failed logins are throttled; a weak token is
refused at start; every response, the export included, carries the security headers."""

from __future__ import annotations

import re
import subprocess
import sys

import httpx
import pytest
from study_helpers import ADMIN, CHROMIUM, CHROMIUM_ARGS, EXPORT_HANG_GUARD_S, browser_marks


def _browser(test):  # noqa: ANN001, ANN202 - the browser marks on one test of the module
    for mark in browser_marks():
        test = mark(test)
    return test


@_browser
def test_the_admin_flow_in_chromium_leaves_no_token_in_any_url(make_server):
    from playwright.sync_api import sync_playwright

    srv = make_server()
    httpx.post(srv.base + "/api/session", json={"pid": "someone"})
    urls: list[str] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        ctx = browser.new_context(accept_downloads=True)
        ctx.set_default_timeout(120_000)  # a hang guard: a loaded machine can take over 30 s for a click
        page = ctx.new_page()
        page.on("request", lambda req: urls.append(req.url))
        page.on("framenavigated", lambda frame: urls.append(frame.url))
        page.goto(srv.base + "/admin")
        page.fill("#token", ADMIN)
        page.click("#login button")
        page.wait_for_selector("#summary")
        page.click("#participants form[action='/admin/unlock'] button")
        page.wait_for_selector("#note")
        assert "unlock someone: done" in page.inner_text("#note")
        with page.expect_download(timeout=EXPORT_HANG_GUARD_S * 1000) as dl:
            page.click("#export", timeout=EXPORT_HANG_GUARD_S * 1000)
        assert dl.value.suggested_filename == "mesh-study-export.zip"
        history = page.evaluate("history.length")
        links = page.eval_on_selector_all("a, form", "els => els.map(e => e.href || e.action)")
        cookies = ctx.cookies()
        page.click("#logout button")
        page.wait_for_selector("#login")
        browser.close()
    assert history >= 2 and urls and links
    for u in [*urls, *links]:
        assert ADMIN not in u and "token=" not in u, u
    (c,) = [c for c in cookies if c["name"] == "mesh_admin"]
    assert c["httpOnly"] and c["sameSite"] == "Strict" and c["path"] == "/admin" and ADMIN not in c["value"]


def test_failed_logins_are_throttled_and_headers_are_on_every_response(make_server):
    srv = make_server()
    with httpx.Client(base_url=srv.base, follow_redirects=False) as client:
        for _ in range(5):
            assert client.post("/admin/login", data={"token": "not-the-admin-token"}).status_code == 401
        r = client.post("/admin/login", data={"token": ADMIN})  # throttled now, even the right token
        assert r.status_code == 429 and "set-cookie" not in r.headers
        assert client.get("/admin/progress.json", headers={"Authorization": f"Bearer {ADMIN}"}).status_code == 401
        for path in ("/", "/healthz", "/api/config", "/static/game.js", "/nothing-here", "/admin"):
            h = client.get(path).headers
            assert h["cache-control"] == "no-store" and h["x-content-type-options"] == "nosniff", path
            assert h["referrer-policy"] == "no-referrer" and "frame-ancestors 'none'" in h["content-security-policy"]
        # Cross-site: a form post carrying the session cookie but not its CSRF token is refused.
    with httpx.Client(base_url=srv.base, follow_redirects=False, transport=httpx.HTTPTransport(
            local_address="127.0.0.2")) as other:
        assert other.post("/admin/login", data={"token": ADMIN}).status_code == 303
        assert other.post("/admin/unlock", data={"pid": "x"}).status_code == 403
        csrf = re.search(r"name='csrf' value='([^']+)'", other.get("/admin").text).group(1)
        assert other.post("/admin/unlock", data={"pid": "x", "csrf": csrf}).status_code == 303


@pytest.mark.parametrize("token", ["a", "aaaaaaaaaaaaaaaaaaaaaaaa", "short-token"])
def test_a_weak_admin_token_is_refused_at_start(token, tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text(f'admin_token = "{token}"\nagents = ["greedy", "random"]\n')
    r = subprocess.run([sys.executable, "-m", "mesh.cli", "study", "serve", "--config", str(cfg), "--port", "0",
                        "--db", f"sqlite:///{tmp_path}/s.db"], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "the admin token is too weak" in r.stderr and "Traceback" not in r.stderr
