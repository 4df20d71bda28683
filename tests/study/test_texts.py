"""The participant-facing texts follow the study's mode unless the researcher wrote their own."""

from __future__ import annotations

import pytest

from mesh.study.config import load_config
from mesh.study.texts import TEXT_SETTINGS


@pytest.mark.parametrize("mode", ["human-human", "mixed"])
def test_the_shipped_texts_follow_the_mode(mode):
    agent, other = load_config(), load_config(mode=mode)
    for key in TEXT_SETTINGS:
        assert getattr(other, key) and getattr(other, key) != getattr(agent, key), key
    assert "another participant" in other.instructions_text and "another participant" in other.consent_text
    if mode == "human-human":
        assert not any("AI partner" in getattr(other, key) for key in TEXT_SETTINGS)


def test_a_researchers_own_text_is_kept(tmp_path):
    cfg = tmp_path / "study.toml"
    cfg.write_text('mode = "human-human"\ntitle = "Team kitchen"\ndebrief_text = "Thanks!"\n')
    got = load_config(cfg)
    assert got.title == "Team kitchen" and got.debrief_text == "Thanks!"
    assert got.instructions_text == load_config(mode="human-human").instructions_text
