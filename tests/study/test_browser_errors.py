"""What a participant reads when the study cannot start, in headless Chromium: plain sentences, and
"Try again" only where trying again can help (an id in use, which the researcher can unlock), never
for a link that cannot work (a malformed id, an id that is not Prolific's)."""

from __future__ import annotations

import httpx
from study_helpers import ADMIN, CHROMIUM, CHROMIUM_ARGS, browser_marks

pytestmark = browser_marks()

PID = "5f0c9e1a2b3c4d5e6f708199"


def _error(page) -> tuple[str, bool]:
    page.wait_for_selector("#view-error:not([hidden])", timeout=15000)
    return page.inner_text("#error-text"), page.is_visible("#retry")


def test_errors_in_plain_words_and_retry_only_where_it_helps(make_server):
    from playwright.sync_api import sync_playwright

    srv = make_server(require_pid=True)
    # the server says the same through the API: retry false where it cannot help
    r = httpx.post(srv.base + "/api/session", json={"pid": "bad id!"})
    assert r.status_code == 400 and r.json()["retry"] is False
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        page = browser.new_context().new_page()
        page.goto(srv.base + "/?PROLIFIC_PID=bad%20id!")
        text, retry = _error(page)
        assert text.startswith("This link's participant id cannot be used") and not retry
        assert "1 to 64" not in text
        page.goto(srv.base + "/?PROLIFIC_PID=test1")
        text, retry = _error(page)
        assert "is not a Prolific id" in text and not retry
        page.goto(srv.base + "/")
        text, retry = _error(page)
        assert "open this study from the link" in text and not retry

        first = browser.new_context().new_page()  # the id in use in another browser: retry can help
        first.goto(srv.base + f"/?PROLIFIC_PID={PID}")
        first.wait_for_selector("#view-consent:not([hidden])")
        second = browser.new_context().new_page()
        second.goto(srv.base + f"/?PROLIFIC_PID={PID}")
        text, retry = _error(second)
        assert "already in use in another browser" in text and retry
        unlocked = httpx.post(srv.base + "/admin/unlock", json={"pid": PID},
                              headers={"Authorization": f"Bearer {ADMIN}"})
        assert unlocked.json()["ok"]
        second.click("#retry")  # after the researcher's unlock, trying again takes the session over
        second.wait_for_selector("#view-consent:not([hidden])", timeout=15000)
        browser.close()
