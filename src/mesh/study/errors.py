"""Errors of the study platform (one clear sentence each)."""

from mesh.errors import MeshError


class StudyConfigError(MeshError):
    """The study configuration (study.toml) is invalid."""


class StudyDBError(MeshError):
    """The database URL is invalid or the database cannot be opened."""
