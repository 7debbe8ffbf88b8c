"""Helpers shared by the readers: JSON loading, numeric fields, camera construction."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping

import numpy as np
import torch

from mvgnn.data.readers.errors import ReaderError
from mvgnn.geometry import Camera, CameraError

__all__ = ["load_json", "make_camera", "numeric_field"]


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
        return Camera.create(K, R, t, dist, image_size, name, dtype=dtype, source=where)
    except CameraError as err:
        raise ReaderError(str(err)) from None
