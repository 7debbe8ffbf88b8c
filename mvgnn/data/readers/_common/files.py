"""Opening a user's file within its limits: the limits themselves (:data:`FILE_LIMITS` by
kind of file, :data:`MAX_NESTING`, :data:`MAX_YAML_NODES`, :data:`MAX_PICKLE_OBJECTS`,
:data:`MAX_PICKLE_BYTES`), special files refused by name, sizes checked before and while a file
is read (:func:`open_user_file`, :func:`read_user_bytes`, :func:`read_user_text`), and
:func:`write_text_atomically` (see :mod:`mvgnn.data.readers._common`).
"""

from __future__ import annotations

import contextlib
import io
import os
import stat
import tempfile
from pathlib import Path

from mvgnn.data.readers.errors import ReaderError

_MB = 1_000_000
_GB = 1_000_000_000

#: The largest file of each kind a reader opens, in bytes (see the module docstring).
FILE_LIMITS: dict[str, int] = {
    "calibration": 10 * _MB,
    "detections": 2 * _GB,
    "frame": 50 * _MB,
    "text": 1 * _GB,
    "mocap": 256 * _MB,
    "pickle": 500 * _MB,
    "ground truth": 500 * _MB,
    "poses": 2 * _GB,
    "noise model": 10 * _MB,
    "pose bank": 1 * _GB,
}
_KIND_WORDS = {
    "calibration": "a calibration file",
    "detections": "a detections file",
    "frame": "a per-frame detections file",
    "text": "a 4D-Association text file",
    "mocap": "a CMU mocap file",
    "pickle": "a pickle",
    "ground truth": "a ground-truth file",
    "poses": "a poses file",
    "noise model": "a noise model file",
    "pose bank": "a pose bank",
}
#: How deep JSON and YAML may nest (a detections JSON nests 6 levels, a poses file 7).
MAX_NESTING = 64
#: How many nodes a YAML file may hold, each ``*alias`` counted as a copy of its ``&anchor``.
MAX_YAML_NODES = 1_000_000
#: How many objects a pickle may build (each opcode run counts one; a copied container its
#: length), and how many it may expand to with shared references counted at each use.
MAX_PICKLE_OBJECTS = 10_000_000
#: How many bytes of numpy array data a pickle may build.
MAX_PICKLE_BYTES = 2 * _GB

_SPECIAL = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _limit(kind: str) -> int:
    if kind not in FILE_LIMITS:
        raise ValueError(f"unknown kind of file {kind!r}; known: {sorted(FILE_LIMITS)}")
    return FILE_LIMITS[kind]


def size_text(n: int) -> str:
    """``n`` bytes for a message: ``"312 bytes"``, ``"12.3 MB"``."""
    if n < 10_000:
        return f"{n:,} bytes"
    for unit, name in ((_GB, "GB"), (_MB, "MB"), (1000, "KB")):
        if n >= unit:
            return f"{n / unit:.3g} {name}"
    return f"{n:,} bytes"  # pragma: no cover


def _what_is(mode: int) -> str | None:
    """What a non-regular file is (``"a named pipe (FIFO)"``), ``None`` for a regular one."""
    if stat.S_ISREG(mode):
        return None
    for test, words in _SPECIAL:
        if test(mode):
            return words
    return "not a regular file"


def refuse_special_file(path, mode: int, kind: str) -> None:
    """Raise :class:`ReaderError` if ``mode`` (of ``os.stat``) is not a regular file's."""
    what = _what_is(mode)
    if what is not None:
        words = _KIND_WORDS.get(kind, "a file")
        raise ReaderError(f"{path}: is {what}, not a regular file; expected {words}")


def _refuse_size(path, size: int, kind: str) -> None:
    limit = _limit(kind)
    if size > limit:
        raise ReaderError(
            f"{path}: {size_text(size)}, over the {size_text(limit)} limit for "
            f"{_KIND_WORDS.get(kind, 'a file')} (FILE_LIMITS[{kind!r}] in "
            "mvgnn.data.readers._common)"
        )


def open_user_file(path: str | os.PathLike, kind: str) -> io.BufferedReader:
    """``path`` opened for reading in binary, checked first: a regular file (a folder, FIFO,
    device or socket is refused by name without opening it) of at most ``FILE_LIMITS[kind]``
    bytes. :class:`ReaderError` naming the file for anything else."""
    try:
        before = os.stat(path)
        refuse_special_file(path, before.st_mode, kind)
        _refuse_size(path, before.st_size, kind)
        # O_NONBLOCK: a FIFO swapped in after the stat opens at once instead of waiting.
        flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
        fd = os.open(path, flags | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0))
    except OSError as err:
        raise ReaderError(f"{path}: cannot be read ({err.strerror})") from None
    try:
        after = os.fstat(fd)
        refuse_special_file(path, after.st_mode, kind)
        _refuse_size(path, after.st_size, kind)
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException as err:
        os.close(fd)
        if isinstance(err, OSError):
            raise ReaderError(f"{path}: cannot be read ({err.strerror})") from None
        raise


def read_user_bytes(path: str | os.PathLike, kind: str) -> bytes:
    """The bytes of the user's file ``path`` (:func:`open_user_file`'s checks; a file that
    grows past the limit while it is read is refused too: no more than the limit is read)."""
    limit = _limit(kind)
    with open_user_file(path, kind) as f:
        try:
            # Asking for the size only: read(n) sets n bytes aside before it reads.
            want = min(os.fstat(f.fileno()).st_size, limit) + 1
            data = f.read(want)
            if len(data) == want:  # more than its size said: it grew, or is /proc-like
                chunks, total = [data], len(data)
                while total <= limit and (chunk := f.read(min(1 << 20, limit + 1 - total))):
                    chunks.append(chunk)
                    total += len(chunk)
                data = b"".join(chunks)
        except OSError as err:
            raise ReaderError(f"{path}: cannot be read ({err.strerror})") from None
    _refuse_size(path, len(data), kind)
    return data


def read_user_text(path: str | os.PathLike, kind: str, encoding: str = "utf-8") -> str:
    """The text of the user's file ``path`` (:func:`read_user_bytes`), decoded."""
    try:
        return read_user_bytes(path, kind).decode(encoding)
    except UnicodeDecodeError as err:
        raise ReaderError(f"{path}: byte {err.start}: not {encoding.upper()} text") from None


def write_text_atomically(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file in the same folder and
    ``os.replace``: a reader sees the old file or the new one, never half of one, and a
    failed write leaves the old file (or none) and no temporary file behind."""
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{path}: cannot be written, folder {path.parent} does not exist")
    fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        # mkstemp creates the file private (0600); a written file is an ordinary one.
        os.chmod(temp, 0o644)
        os.replace(temp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temp)
        raise
    return path
