"""A stream of the whitespace-separated numbers of a text file, read all at once.

The 4D-Association text formats are streams of numbers whose line breaks carry no meaning
(C++ ``>>`` reads them). Every token is converted with numpy in one call and read by an
index, rather than line by line in Python; the line of a token is only worked out when an
error needs it.
"""

from __future__ import annotations

import os
import re

import numpy as np

from mvgnn.data.readers._common import read_user_bytes
from mvgnn.data.readers.errors import ReaderError

__all__ = ["NumberStream"]

_TOKEN = re.compile(rb"\S+")


class NumberStream:
    """The numbers of ``path`` as float64, consumed front to back with :meth:`take`.

    A token that is not a finite number ends the usable stream there: a read that reaches it
    raises :class:`ReaderError` naming the token and its line, with the caller's position.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        self._data = read_user_bytes(self.path, "text")
        tokens = self._data.split()
        try:
            values = np.array(tokens, dtype=np.float64)
        except ValueError:
            values = None
        self._bad: int | None = None
        if values is None:
            self._bad = _first_non_number(tokens)
            values = np.array(tokens[: self._bad], dtype=np.float64)
        finite = np.isfinite(values)
        if not finite.all():
            self._bad = int(np.argmin(finite))
            values = values[: self._bad]
        self.values = values
        self.count = len(tokens)
        self.pos = 0

    # --- reading ----------------------------------------------------------------------
    def take(self, n: int, where: str) -> np.ndarray:
        """The next ``n`` numbers (a view); ``where`` says what they are, for the error."""
        end = self.pos + n
        if end > len(self.values):
            self._fail_short(n, where)
        out = self.values[self.pos : end]
        self.pos = end
        return out

    def take_count(self, where: str, *, maximum: int = 1_000_000) -> int:
        """The next number as a count: an integer in ``[0, maximum]``."""
        start = self.pos
        value = float(self.take(1, where)[0])
        if value != int(value) or not 0 <= value <= maximum:
            raise ReaderError(
                f"{self.path}: line {self.line_of(start)}: {where}: found {value:g}, expected "
                f"a whole number in [0, {maximum}]"
            )
        return int(value)

    def expect_end(self, where: str) -> None:
        """Raise if numbers (or any token) remain after the last expected one."""
        if self.pos != self.count:
            extra = self.count - self.pos
            raise ReaderError(
                f"{self.path}: line {self.line_of(self.pos)}: {extra} token(s) left after "
                f"{where}, expected the end of the file"
            )

    # --- positions ------------------------------------------------------------------------
    def line_of(self, index: int) -> int:
        """1-based line of token ``index`` (the last line for an index past the end)."""
        offset = None
        for i, match in enumerate(_TOKEN.finditer(self._data)):
            if i == index:
                offset = match.start()
                break
        if offset is None:
            offset = len(self._data.rstrip())
        return self._data.count(b"\n", 0, offset) + 1

    def _fail_short(self, n: int, where: str):
        if self._bad is not None and self.pos + n > self._bad:
            token = self._data.split()[self._bad].decode(errors="replace")
            raise ReaderError(
                f"{self.path}: line {self.line_of(self._bad)}: {where}: token {token!r} is not "
                f"a finite number"
            )
        have = len(self.values) - self.pos
        raise ReaderError(
            f"{self.path}: line {self.line_of(self.count)}: file ends early: {where} needs "
            f"{n} number(s), {have} left (truncated file?)"
        )


def _first_non_number(tokens: list[bytes]) -> int:
    for i, token in enumerate(tokens):
        try:
            float(token)
        except ValueError:
            return i
    return len(tokens)
