"""The recogniser's error type."""

from __future__ import annotations

from mesh.errors import MeshError


class StrategyError(MeshError):
    """Strategy recognition cannot run on this input; ``str(err)`` says why in one sentence."""
