"""Named exceptions of the bag package, each with a one-line message naming the file and the
problem: the CLI prints ``fcp-bag: error: <message>`` and exits with ``exit_code``, without a
traceback; the recorder logs a :class:`BagWriteError` and the graph keeps running.
"""
from __future__ import annotations

__all__ = [
    "BagError", "BagNotFoundError", "NotMcapError", "TruncatedBagError", "CorruptBagError",
    "UnsupportedBagError", "MissingTypesError", "UnknownTypeError", "BagOpenError", "BagWriteError",
]


class BagError(Exception):
    """Base class: a bag cannot be read or written.  ``str(err)`` is one line."""

    exit_code = 1

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


class BagNotFoundError(BagError, FileNotFoundError):
    """The bag file does not exist."""


class NotMcapError(BagError):
    """The file exists but is not an MCAP file (wrong magic)."""


class TruncatedBagError(BagError):
    """The file ends before anything readable: no complete header or no complete chunk."""


class CorruptBagError(BagError):
    """A record inside the file is damaged (CRC mismatch, impossible length, bad summary)."""


class UnsupportedBagError(BagError):
    """A valid MCAP file this project cannot use (profile is not ros2, encoding not cdr...)."""


class UnknownTypeError(BagError, LookupError):
    """A message type is not installed (no .msg definition / no Python module)."""


class MissingTypesError(BagError):
    """None of the bag's selected topics has an installed type."""


class BagOpenError(BagError, OSError):
    """The output bag cannot be created (unwritable directory, no permission...)."""


class BagWriteError(BagError, OSError):
    """Writing to an open bag failed (disk full, I/O error); the bag is closed as far as
    possible and further writes raise this error again."""
