"""MESH: human-AI coordination by strategy matching."""

__version__ = "0.1.0"
