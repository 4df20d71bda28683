"""The analysis package's error type."""

from mesh.errors import MeshError


class AnalysisError(MeshError):
    """The study tables cannot be analysed (missing columns, no usable participants, empty measure)."""
