"""The Overcooked-AI game: layouts, the batched engine, events, observations, state dicts.

Quick start::

    from mesh.env import Engine, featurize
    eng = Engine("cramped_room")          # 2019 rules by default
    state = eng.reset(256)                # 256 games at once
    res = eng.step(state, actions)        # actions: (256, 2) ints 0..5, in place
    obs = featurize(eng.layout, state)    # (256, 2, 96) float32
"""

from mesh.env.engine import Engine, StepResult
from mesh.env.events import Events
from mesh.env.features import N_FEATURES, feature_names, featurize, lossless
from mesh.env.layout import STUDY_LAYOUTS, Layout, layout_names, load_layout
from mesh.env.state import ACTION_NAMES, N_ACTIONS, GameState
from mesh.env.statedict import state_from_dict, state_to_dict, state_to_legacy_dict

__all__ = [
    "Engine", "StepResult", "Events", "GameState", "Layout", "load_layout", "layout_names", "STUDY_LAYOUTS",
    "featurize", "lossless", "feature_names", "N_FEATURES", "N_ACTIONS", "ACTION_NAMES",
    "state_from_dict", "state_to_dict", "state_to_legacy_dict",
]
