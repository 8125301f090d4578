"""The error raised when a scene file cannot be turned into a :class:`SemanticScene`."""

from __future__ import annotations


class SceneLoadError(ValueError):
    """A scene file is unreadable, has no geometry / labels, or does not match its sidecar.

    The message names the file, what is missing and how to fix it.
    """
