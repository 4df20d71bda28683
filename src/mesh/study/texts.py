"""The participant-facing texts of each study mode.

The shipped ``study.toml`` words its title, consent, instructions and debrief for a study with AI
partners. A study in another mode whose config leaves one of these texts at the shipped wording gets
the wording of its mode instead (:func:`mode_texts`); a text the researcher wrote is kept as is.
"""

from __future__ import annotations

TEXT_SETTINGS = ("title", "consent_text", "instructions_text", "debrief_text")

_HUMAN_HUMAN = {
    "title": "Cooking together",
    "consent_text": (
        "This is a research study about how people cooperate in a cooking game. You will play short "
        "rounds of a game together with another participant, who joins over the internet at the same "
        "time. It takes about 20 minutes. Your game actions are recorded anonymously under your "
        "participant id. You may stop at any time."),
    "instructions_text": (
        "You and another participant run a kitchen together. Make onion soup: put three onions into a "
        "pot, wait for it to cook (a red number on the pot counts up until the soup is ready), scoop "
        "the soup up with a dish and bring it to the serving window. Every soup served counts.\n\n"
        "Arrow keys: move (you turn to face the direction you press; hold a key to keep walking). "
        "Space: pick up or put down what you are facing (onions, dishes, soup, the pot, counters).\n\n"
        "Your chef is the one in the coloured frame: above the kitchen, YOU stands next to its hat; "
        "your partner controls the other chef. Before each round you wait until another participant "
        "is free; a short countdown (with a chime) then starts the round, so keep this tab open."),
    "debrief_text": (
        "Thank you for taking part. This study records how two people coordinate in a shared "
        "kitchen; your games help us understand teamwork and build AI teammates that coordinate "
        "better with people. If you have questions, contact the research team through the study page."),
}

_MIXED = {
    "title": "Cooking with partners",
    "instructions_text": _HUMAN_HUMAN["instructions_text"].replace(
        "You and another participant run a kitchen together.",
        "You run a kitchen together with a partner: in some rounds another participant, in the others "
        "an AI partner.").replace(
        "Before each round you wait", "Before a round with another participant you wait"),
    "consent_text": (
        "This is a research study about how people cooperate with each other and with AI partners in a "
        "cooking game. You will play short rounds of a game, some with another participant and some "
        "with an AI partner, and answer a few questions. It takes about 20 minutes. Your answers and "
        "game actions are recorded anonymously under your participant id. You may stop at any time."),
}

_MIXED["debrief_text"] = (
    "Thank you for taking part. This study compares how people coordinate with another person and with "
    "AI partners; your data helps us build AI teammates that coordinate better with people. If you have "
    "questions, contact the research team through the study page.")

MODE_TEXTS: dict[str, dict[str, str]] = {"human-human": _HUMAN_HUMAN, "mixed": _MIXED}


def mode_texts(settings: dict, shipped: dict) -> dict:
    """``settings`` with every text still at its ``shipped`` (human-agent) wording replaced by the
    wording of ``settings["mode"]``."""
    texts = MODE_TEXTS.get(str(settings.get("mode", "")), {})
    out = dict(settings)
    for key, text in texts.items():
        if out.get(key) == shipped.get(key):
            out[key] = text
    return out
