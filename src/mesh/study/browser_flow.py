"""A participant's way in a browser page from the study link to the game view (consent, instructions),
for the page screenshots (docs/figures/study/make_screenshots.py) and the browser tests.

``page`` is a Playwright page (sync API); this module needs nothing of Playwright itself.
"""

from __future__ import annotations


def consent_to_game(page, url: str) -> None:
    """Open ``url``, agree to the consent form, continue past the instructions; return on the game view."""
    page.goto(url)
    page.wait_for_selector("#view-consent:not([hidden])")
    page.check("#agree")
    page.click("#consent-submit")
    page.wait_for_selector("#view-instructions:not([hidden])")
    page.click("#instructions-continue")
    page.wait_for_selector("#view-game:not([hidden])")


__all__ = ["consent_to_game"]
