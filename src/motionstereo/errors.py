"""Error types shared by every stage.

Bad input raises :class:`InputError` with a message that names the file (or argument) and the
problem; the command line prints that message without a traceback.
"""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """Input that cannot be used: a malformed file, a wrong shape, an empty range.

    Args:
        message: What is wrong, in the user's terms.
        source: The file or argument at fault, named at the start of the message.
    """

    def __init__(self, message: str, source: str | Path | None = None) -> None:
        self.source = None if source is None else str(source)
        super().__init__(message if source is None else f"{source}: {message}")
