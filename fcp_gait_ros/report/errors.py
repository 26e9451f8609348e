"""The one exception of the report package: a one-line message for the user."""
from __future__ import annotations

__all__ = ["ReportError"]


class ReportError(Exception):
    """An input cannot be used (missing, unknown kind, incomplete...).  ``str()`` is one line."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))
