"""The files and numbers of a detections input: camera sub-folders, per-frame files (special
files refused by name), frame numbers from file names, the views asked for, number ranges in
messages.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

from mvgnn.data.readers._common import refuse_special_file
from mvgnn.data.readers.errors import ReaderError

#: The largest frame number (int64's): a file may number its frames from 0 to this.
MAX_FRAME_NUMBER = 2**63 - 1
_DIGITS = re.compile(r"\d+")
_SPLIT_DIGITS = re.compile(r"(\d+)")
_SHOWN_NUMBERS = 8


def format_numbers(numbers) -> str:
    """``[0, 1, 2, 5, 7, 8]`` -> ``"0-2, 5, 7, 8"``; runs of 3 or more as ranges, the first
    few pieces only."""
    numbers = sorted(numbers)
    pieces: list[str] = []
    start = 0
    for i in range(1, len(numbers) + 1):
        if i < len(numbers) and numbers[i] == numbers[i - 1] + 1:
            continue
        run = numbers[start:i]
        pieces += [f"{run[0]}-{run[-1]}"] if len(run) >= 3 else [str(n) for n in run]
        start = i
    if len(pieces) > _SHOWN_NUMBERS:
        pieces = [*pieces[:_SHOWN_NUMBERS], "..."]
    return ", ".join(pieces)


def natural_key(name: str) -> tuple:
    """Sort key ordering the digit runs of a name as integers (``x9`` before ``x10``)."""
    return tuple(
        (0, int(piece)) if piece.isdecimal() else (1, piece) for piece in _SPLIT_DIGITS.split(name)
    )


def sub_folders(folder: Path) -> list[Path]:
    """The non-hidden sub-folders of ``folder``, in natural order."""
    try:
        entries = list(os.scandir(folder))
    except OSError as err:
        raise ReaderError(f"{folder}: cannot be read ({err.strerror})") from None
    found = [Path(e.path) for e in entries if e.is_dir() and not e.name.startswith(".")]
    return sorted(found, key=lambda p: natural_key(p.name))


def _special_mode(entry: os.DirEntry) -> int | None:
    """The ``st_mode`` of an entry that is neither a regular file nor a folder (a FIFO, a
    device, a socket; a link followed), ``None`` for others and for a broken link."""
    if entry.is_file() or entry.is_dir():
        return None
    try:
        return entry.stat().st_mode
    except OSError:
        return None


def files_ending(folder: Path, suffix: str, kind: str = "frame") -> list[Path]:
    """The non-hidden files of ``folder`` whose name ends with ``suffix``; such a name on a
    FIFO, a device or a socket raises :class:`ReaderError` naming it (it is never opened: a
    FIFO would wait for a writer forever), as a file of ``kind`` (of
    :data:`~mvgnn.data.readers._common.FILE_LIMITS`)."""
    try:
        entries = list(os.scandir(folder))
    except OSError as err:
        raise ReaderError(f"{folder}: cannot be read ({err.strerror})") from None
    found = []
    for e in entries:
        if not e.name.endswith(suffix) or e.name.startswith("."):
            continue
        if e.is_file():
            found.append(Path(e.path))
        elif (mode := _special_mode(e)) is not None:
            refuse_special_file(e.path, mode, kind)
    return found


def has_file_ending(folder: Path, suffix: str) -> bool:
    """Whether ``folder`` holds a non-hidden file ending with ``suffix`` (stops at the first;
    a FIFO, device or socket of such a name counts, for :func:`files_ending` to refuse)."""
    try:
        with os.scandir(folder) as entries:
            return any(
                e.name.endswith(suffix)
                and not e.name.startswith(".")
                and (e.is_file() or _special_mode(e) is not None)
                for e in entries
            )
    except OSError:
        return False


def number_files(folder: Path, files: Sequence[Path], suffix: str) -> dict[int, Path]:
    """Frame number -> file, ascending: the last run of digits of each name before
    ``suffix``, as an integer; files without digits take their position in a natural sort.

    Raises :class:`ReaderError` naming the files when two hold the same number or when some
    are numbered and some are not.
    """
    numbered: dict[int, Path] = {}
    plain: list[Path] = []
    for path in sorted(files, key=lambda p: (natural_key(p.name), p.name)):
        digits = _DIGITS.findall(path.name[: len(path.name) - len(suffix)])
        if not digits:
            plain.append(path)
            continue
        number = int(digits[-1])
        if number > MAX_FRAME_NUMBER:
            raise ReaderError(
                f"{path}: frame number {digits[-1]} (the last digits of the name) is over "
                f"{MAX_FRAME_NUMBER}, the largest frame number"
            )
        if number in numbered:
            raise ReaderError(
                f"{folder}: {numbered[number].name} and {path.name} both hold frame number "
                f"{number}, expected one file per frame"
            )
        numbered[number] = path
    if numbered and plain:
        some = next(iter(numbered.values()))
        raise ReaderError(
            f"{folder}: {plain[0].name} has no frame number in its name but {some.name} has; "
            "expected every file of a camera numbered (or none)"
        )
    if plain:
        return dict(enumerate(plain))
    return dict(sorted(numbered.items()))


def check_frame_number(number: int, where: str) -> None:
    """Raise :class:`ReaderError` (``where``: the file and the field) unless ``number`` is a
    frame number: an integer from 0 to :data:`MAX_FRAME_NUMBER`."""
    if not 0 <= number <= MAX_FRAME_NUMBER:
        raise ReaderError(
            f"{where}: {number}, expected a frame number from 0 to {MAX_FRAME_NUMBER}"
        )


def select_views(available: Sequence[str], views: Sequence[str] | None, source) -> list[str]:
    """``views`` (in that order) if given, each one of ``available``, else ``available``."""
    if views is None:
        return list(available)
    if isinstance(views, str):
        raise ValueError(f"views={views!r}: expected a list of camera names, not one name")
    views = [str(v) for v in views]
    if not views:
        raise ValueError("views=[]: expected at least one camera name")
    if len(set(views)) != len(views):
        raise ValueError(f"views={views}: the names repeat, expected unique camera names")
    lacking = [v for v in views if v not in available]
    if lacking:
        raise ReaderError(
            f"{source}: no camera {lacking[0]!r} in the detections; their cameras are "
            f"{list(available)}"
        )
    return views
