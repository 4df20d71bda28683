"""The shipped testbed's MESH-from-data recognition refits exactly from its own inputs.

`mesh run hidden-train` made each kitchen's ``hidden_recognition.json`` from team games of the training
partners (:func:`mesh.experiments.hidden.models.build`); this replays those games and the HMM + K-means
grid on this machine and compares every field the fit wrote (one kitchen of each family).
"""

from __future__ import annotations

import json

import pytest

from mesh.experiments.hidden import models
from mesh.experiments.hidden.family import family_of
from mesh.experiments.hidden.recognise import recognise
from mesh.policies import artifacts


@pytest.mark.parametrize("layout", ["signal_split", "handover_wall"])
def test_the_shipped_recognition_refits_identically(layout):
    shipped = json.loads(artifacts.artifact_path("train", layout, models.RECOGNITION, ".json").read_text())
    data = shipped["data"]
    assert (data["games_per_partner"], data["seed"]) == (models.DATA_GAMES, models.DATA_SEED)
    games = family_of(layout).team_games(layout, data["split"], data["games_per_partner"], seed=data["seed"])
    rec = recognise(games)
    refit = rec.to_dict()
    assert refit == {k: shipped[k] for k in refit}
    assert models.response_names(rec) == shipped["responses"]  # each found strategy's cook
