"""Parsing a user's file within the limits (:mod:`~mvgnn.data.readers._common.files`): JSON
(:func:`load_json`, its nesting checked before it is parsed: :func:`check_json_depth`), YAML
(:func:`load_yaml`, nodes and nesting counted while it is composed), a ``.npy`` header
(:func:`read_npy_header`), and the fields of a calibration (:func:`numeric_field`,
:func:`make_camera`).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping

import numpy as np
import torch

from mvgnn.data.readers._common.files import (
    MAX_NESTING,
    MAX_YAML_NODES,
    read_user_bytes,
    read_user_text,
    size_text,
)
from mvgnn.data.readers.errors import ReaderError
from mvgnn.geometry import Camera, CameraError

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

    try:  # libyaml's parser: Python's scanner looks ahead character by character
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
                        event,
                        f"the alias *{event.anchor} is inside the node it names "
                        "(a recursive structure); refused",
                    )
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
