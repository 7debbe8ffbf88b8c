"""The one error type of the readers."""

from __future__ import annotations

__all__ = ["ReaderError"]


class ReaderError(ValueError):
    """A file that cannot be read as its format says.

    The message names the file, the position in it (line, frame, camera, key, ...) and what
    was expected there, so a user can open the file and find the fault.
    """
