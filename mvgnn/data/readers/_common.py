"""Helpers shared by the readers: JSON loading, numeric fields, camera construction."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from mvgnn.data.readers.errors import ReaderError
from mvgnn.geometry import Camera, CameraError

__all__ = ["load_json", "make_camera", "numeric_field", "write_text_atomically"]


def load_json(path: str | os.PathLike):
    """Parsed JSON; :class:`ReaderError` naming the file and line for a broken file."""
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except OSError as err:
        raise ReaderError(f"{path}: cannot be read ({err.strerror})") from None
    except json.JSONDecodeError as err:
        raise ReaderError(
            f"{path}: line {err.lineno}, column {err.colno}: not valid JSON ({err.msg})"
        ) from None
    except UnicodeDecodeError as err:
        raise ReaderError(f"{path}: byte {err.start}: not UTF-8 text") from None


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
