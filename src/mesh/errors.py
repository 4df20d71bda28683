"""The project's own exception types: each carries one clear sentence for the user."""


class MeshError(Exception):
    """Base class for errors a user can cause; ``str(err)`` is one clear sentence."""


class LayoutError(MeshError):
    """A layout name is unknown or a layout file is malformed."""


class ActionError(MeshError):
    """An action is out of range or has the wrong shape."""


class StateError(MeshError):
    """A state dict cannot be converted (malformed or not representable)."""


class DataError(MeshError):
    """A data file is missing, unreadable or corrupted."""


class ArtifactError(MeshError):
    """A needed artefact (model, cache entry) is missing; the message names the command that makes it."""
