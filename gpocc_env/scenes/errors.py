"""The error raised when a scene file cannot be turned into a :class:`SemanticScene`."""

from __future__ import annotations

from typing import Literal

LoadFailure = Literal["missing", "unreadable", "unlabelled", "unsupported", "implausible", "invalid"]
LOAD_FAILURES: tuple[str, ...] = (
    "missing",
    "unreadable",
    "unlabelled",
    "unsupported",
    "implausible",
    "invalid",
)


class SceneLoadError(ValueError):
    """A scene file is missing, unreadable, has no geometry / labels, or does not match its sidecar.

    The message names the file, what is missing and how to fix it; ``reason`` says which failure it is,
    so that callers (the env, the command lines) can tell a missing file from an unlabelled one.

    Attributes:
        reason: ``"missing"`` (no such file), ``"unreadable"`` (corrupt or truncated), ``"unlabelled"``
            (geometry without classes), ``"unsupported"`` (file type or layout), ``"implausible"``
            (sizes or axes that cannot be an indoor scene: wrong unit or up axis), ``"invalid"`` (other).
    """

    def __init__(self, message: str, reason: LoadFailure = "invalid") -> None:
        super().__init__(message)
        if reason not in LOAD_FAILURES:
            raise ValueError(f"SceneLoadError: reason must be one of {LOAD_FAILURES}, got {reason!r}")
        self.reason: LoadFailure = reason

    def __reduce__(self):  # keep the reason through pickling (vector-env workers send errors back)
        return (type(self), (str(self), self.reason))
