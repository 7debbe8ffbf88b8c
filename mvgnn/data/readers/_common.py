"""Helpers shared by the readers: opening a user's file, JSON / YAML loading, numeric fields,
camera construction.

**Every file a reader opens goes through** :func:`open_user_file` (or :func:`read_user_bytes` /
:func:`read_user_text` / :func:`load_json` / :func:`load_yaml`, built on it), which makes a
user's file safe to open whatever it is:

* only a regular file is opened: a folder, a named pipe (FIFO), a device (``/dev/zero``) or a
  socket is refused by name from ``os.stat``, before anything opens it (a FIFO is never
  opened: that would wait for a writer forever); the file is then opened with
  ``O_NONBLOCK`` and checked again, so one swapped in meanwhile is refused too;
* its size is checked against the limit of its kind (:data:`FILE_LIMITS`) before it is
  read, and no more than the limit is ever read;
* JSON and YAML may nest at most :data:`MAX_NESTING` levels (a detections JSON nests 6, a
  poses file 7), so a 100,000-deep ``[[[...]]]`` is one :class:`ReaderError`, not a
  ``RecursionError``; a YAML file may hold at most :data:`MAX_YAML_NODES` nodes counting each
  ``*alias`` as a copy of what it names, so a "billion laughs" file is refused while it is
  parsed;
* pickles (:mod:`mvgnn.data.readers._safe_pickle`) may build at most
  :data:`MAX_PICKLE_OBJECTS` objects and :data:`MAX_PICKLE_BYTES` of array data, and expand
  (shared references counted at each use) to at most :data:`MAX_PICKLE_OBJECTS` objects.

The limits (``FILE_LIMITS[kind]``, in bytes; the readers look them up at each call, so a
program that needs more can raise one):

=================  ========  ================================================================
kind               limit     files
=================  ========  ================================================================
``calibration``    10 MB     rig YAML / JSON; VoxelPose, 4D-Association, Panoptic calibrations
                             (Panoptic's, 521 cameras: 0.25 MB)
``detections``     2 GB      the mvgnn detections JSON; one camera's MMPose video JSON
``frame``          50 MB     one frame's file: OpenPose ``*_keypoints.json``, MMPose image
                             JSON, Panoptic ``body3DScene_*.json``
``text``           1 GB      4D-Association ``detection/*.txt``, ``gt.txt``, ``skel.txt``
                             (Shelf's: 1 MB)
``mocap``          256 MB    CMU ASF / AMC (the longest CMU clip: ~10 MB)
``pickle``         500 MB    VoxelPose's detection pickle
``ground truth``   500 MB    ``actorsGT.mat`` / ``actorsGT.npy``
``poses``          2 GB      ``poses.json`` / ``predictions.json``
``noise model``    10 MB     a detection noise model YAML
``pose bank``      1 GB      a pose bank ``.npz`` (also its unpacked size)
=================  ========  ================================================================
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import stat
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from mvgnn.data.readers.errors import ReaderError
from mvgnn.geometry import Camera, CameraError

__all__ = [
    "FILE_LIMITS",
    "MAX_NESTING",
    "MAX_PICKLE_BYTES",
    "MAX_PICKLE_OBJECTS",
    "MAX_YAML_NODES",
    "check_json_depth",
    "load_json",
    "load_yaml",
    "make_camera",
    "numeric_field",
    "open_user_file",
    "read_npy_header",
    "read_user_bytes",
    "read_user_text",
    "refuse_special_file",
    "size_text",
    "write_text_atomically",
]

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


# --- JSON -------------------------------------------------------------------------------------
_NOT_JSON_BRACKETS = bytes(sorted(set(range(256)) - set(b'[]{}"')))
_JSON_STRING = re.compile(rb'"[^"]*"')
_JSON_STEP = np.zeros(256, dtype=np.int8)
_JSON_STEP[list(b"[{")] = 1
_JSON_STEP[list(b"]}")] = -1
_DEPTH_CHUNK = 1 << 24


def check_json_depth(data: bytes, path) -> None:
    """Raise :class:`ReaderError` if the JSON text ``data`` nests deeper than
    :data:`MAX_NESTING` (brackets inside strings do not count). A few passes at C speed:
    escapes removed, everything but brackets and quotes dropped, strings dropped, then the
    running depth by numpy in chunks."""
    limit = MAX_NESTING
    # \\ before \": JSON pairs backslashes from the left; outside strings a backslash is
    # invalid JSON anyway (the parser reports it).
    reduced = data.replace(b"\\\\", b"").replace(b'\\"', b"").translate(None, _NOT_JSON_BRACKETS)
    if b'"' in reduced:
        reduced = _JSON_STRING.sub(b"", reduced)
    if len(reduced) <= limit:
        return
    codes = np.frombuffer(reduced, dtype=np.uint8)
    depth = 0
    for start in range(0, len(codes), _DEPTH_CHUNK):
        steps = _JSON_STEP[codes[start : start + _DEPTH_CHUNK]]
        running = np.cumsum(steps, dtype=np.int64) + depth
        if int(running.max()) > limit:
            raise ReaderError(
                f"{path}: JSON nested more than {limit} levels deep, over the limit "
                "(MAX_NESTING in mvgnn.data.readers._common)"
            )
        depth = int(running[-1])


def _json_text(path, kind: str) -> str:
    data = read_user_bytes(path, kind)
    check_json_depth(data, path)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ReaderError(f"{path}: byte {err.start}: not UTF-8 text") from None


def load_json(path: str | os.PathLike, kind: str, *, parse_constant=None):
    """Parsed JSON of the user's file ``path`` (:func:`open_user_file`'s checks, at most
    :data:`MAX_NESTING` levels deep); :class:`ReaderError` naming the file (and the line of a
    broken file). ``parse_constant`` as :func:`json.loads` (a ``ValueError`` it raises
    becomes the message)."""
    text = _json_text(path, kind)
    try:
        return json.loads(text, parse_constant=parse_constant)
    except json.JSONDecodeError as err:
        raise ReaderError(
            f"{path}: line {err.lineno}, column {err.colno}: not valid JSON ({err.msg})"
        ) from None
    except RecursionError:  # not reached after check_json_depth; never a traceback
        raise ReaderError(f"{path}: JSON nested more than {MAX_NESTING} levels deep") from None
    except ValueError as err:  # parse_constant's, or an integer of > 4300 digits
        raise ReaderError(f"{path}: {err}") from None


# --- YAML -------------------------------------------------------------------------------------
_YAML_LOADER = None


def _bounded_yaml_loader():
    """A safe YAML loader (libyaml's parser where PyYAML has it, else ``yaml.SafeLoader``'s)
    whose composer counts the nodes, each alias as the size of what it names, and their
    depth, refusing past :data:`MAX_YAML_NODES` / :data:`MAX_NESTING` (built on first use:
    only YAML readers import yaml)."""
    global _YAML_LOADER
    if _YAML_LOADER is not None:
        return _YAML_LOADER
    import yaml
    from yaml.composer import Composer
    from yaml.constructor import SafeConstructor
    from yaml.resolver import Resolver

    try:  # libyaml's parser: its scanner's look-ahead costs ~1000x less than Python's
        from yaml.cyaml import CParser
    except ImportError:  # pragma: no cover (a PyYAML built without libyaml)
        CParser = None
    if CParser is not None:

        class Base(Composer, CParser, SafeConstructor, Resolver):
            def __init__(self, stream):
                CParser.__init__(self, stream)
                Composer.__init__(self)
                SafeConstructor.__init__(self)
                Resolver.__init__(self)

    else:  # pragma: no cover
        Base = yaml.SafeLoader

    class BoundedSafeLoader(Base):
        """Composes with :class:`yaml.composer.Composer` (the node counts) on libyaml's
        events where it is there, constructs with the safe constructor."""

        def __init__(self, stream, source):
            super().__init__(stream)
            self._source = source
            self._total = 0  # nodes composed so far, aliases expanded
            self._depth = 0
            self._anchored: dict[int, int] = {}  # id(anchored node) -> its expanded size

        def _fault(self, event, message: str) -> ReaderError:
            return ReaderError(f"{self._source}: line {event.start_mark.line + 1}: {message}")

        def _count(self, n: int, event) -> None:
            self._total += n
            if self._total > MAX_YAML_NODES:
                raise self._fault(
                    event,
                    f"the YAML holds more than {MAX_YAML_NODES:,} nodes, each *alias counted "
                    "as a copy of the &anchor it names (the limit, MAX_YAML_NODES in "
                    "mvgnn.data.readers._common); refused",
                )

        def compose_node(self, parent, index):
            event = self.peek_event()
            if isinstance(event, yaml.AliasEvent):
                node = super().compose_node(parent, index)
                size = self._anchored.get(id(node))
                if size is None:  # the anchor is still being composed: a node inside itself
                    raise self._fault(
                        event, f"the alias *{event.anchor} is inside the node it names "
                        "(a recursive structure); refused",
                    )  # fmt: skip
                self._count(size, event)
                return node
            self._depth += 1
            if self._depth > MAX_NESTING:
                raise self._fault(event, _yaml_depth_message())
            start = self._total
            self._count(1, event)
            node = super().compose_node(parent, index)
            self._depth -= 1
            if getattr(event, "anchor", None) is not None:
                self._anchored[id(node)] = self._total - start
            return node

    _YAML_LOADER = BoundedSafeLoader
    return _YAML_LOADER


def _yaml_depth_message() -> str:
    return (
        f"YAML nested more than {MAX_NESTING} levels deep (the limit, MAX_NESTING in "
        "mvgnn.data.readers._common)"
    )


def load_yaml(path: str | os.PathLike, kind: str):
    """Parsed YAML (safe tags only) of the user's file ``path``: :func:`open_user_file`'s
    checks, at most :data:`MAX_NESTING` levels and :data:`MAX_YAML_NODES` nodes (aliases
    expanded); :class:`ReaderError` naming the file and the line."""
    import yaml

    text = read_user_text(path, kind)
    loader = _bounded_yaml_loader()(text, str(path))
    try:
        return loader.get_single_data()
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        if isinstance(err, yaml.MarkedYAMLError) and err.problem:
            what = f"{err.context}: {err.problem}" if err.context else err.problem
        else:
            what = " ".join(str(err).split())
        if "maximum nesting depth" in what:  # libyaml's own bound (1000), past ours
            raise ReaderError(f"{path}: {where}{_yaml_depth_message()}") from None
        raise ReaderError(f"{path}: {where}not valid YAML ({what})") from None
    except RecursionError:  # not reached with the depth bound; never a traceback
        raise ReaderError(f"{path}: {_yaml_depth_message()}") from None
    finally:
        loader.dispose()


# --- numpy ------------------------------------------------------------------------------------
def read_npy_header(f, path, available: int, *, unreadable_ok: bool = False) -> np.dtype | None:
    """Read a ``.npy`` header from ``f`` (left just after it) and give its dtype; raise
    :class:`ReaderError` unless its array (if not of objects, which are pickled) needs at most
    what is left of the ``available`` bytes: numpy allocates the shape a header declares
    before it reads the data. ``unreadable_ok``: ``None`` for a header that cannot be read
    (left for ``np.load`` to report), instead of a :class:`ReaderError`."""
    version = shape = dtype = None
    try:
        version = np.lib.format.read_magic(f)
        read_header = {
            (1, 0): np.lib.format.read_array_header_1_0,
            (2, 0): np.lib.format.read_array_header_2_0,
        }.get(version)
        if read_header is not None:
            shape, _, dtype = read_header(f)
    except ValueError as err:
        if unreadable_ok:
            return None
        raise ReaderError(f"{path}: not a readable .npy file ({err}); truncated?") from None
    if dtype is None:
        if unreadable_ok:
            return None
        raise ReaderError(f"{path}: .npy format version {version} is not supported")
    if not dtype.hasobject:
        need = int(np.prod(shape, dtype=object)) * dtype.itemsize
        left = available - f.tell()
        if need > left:
            raise ReaderError(
                f"{path}: not a readable .npy file (its header declares a {dtype} array of "
                f"shape {tuple(shape)}, {size_text(need)}, but {size_text(max(left, 0))} "
                "follow); truncated?"
            )
    return dtype


def numeric_field(entry: Mapping, key: str, size: int | None, where: str) -> np.ndarray:
    """``entry[key]`` flattened to float64, checked for ``size`` values, all finite."""
    if key not in entry:
        raise ReaderError(f"{where}: missing key {key!r}")
    try:
        values = np.asarray(entry[key], dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ReaderError(f"{where}: key {key!r} is not a (nested) list of numbers") from None
    if size is not None and values.size != size:
        raise ReaderError(f"{where}: key {key!r} has {values.size} values, expected {size}")
    if not np.isfinite(values).all():
        raise ReaderError(f"{where}: key {key!r} has a NaN or infinite value")
    return values


def make_camera(K, R, t, dist, image_size, name: str, where: str, dtype: torch.dtype) -> Camera:
    """``Camera.create`` with its :class:`CameraError` turned into a :class:`ReaderError`."""
    try:
        return Camera.create(
            K, R, t, dist, image_size, name, dtype=dtype, source=where, require_image_size=True
        )
    except CameraError as err:
        raise ReaderError(str(err)) from None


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
