"""The one error type the library raises for bad input; the CLI maps it to one line and exit 2."""

from __future__ import annotations

from pathlib import Path


class MmocapError(Exception):
    """A user-facing error: bad input, a missing file, an unusable option.

    The message is one line that names the file, key or argument at fault. ``source`` (a path or
    an argument name) is prefixed to the message when given.
    """

    def __init__(self, message: str, source: str | Path | None = None):
        self.source = None if source is None else str(source)
        super().__init__(f"{self.source}: {message}" if self.source else message)
