"""``predictions.json``: mvgnn's file of 3D pose predictions, one entry per evaluated frame.

Layout::

    {"joints": "shelf14", "units": "mm",
     "frames": [{"frame": k, "poses": [[[x, y, z] x J] x P], "scores": [s x P]}, ...]}

(optionally, per frame, ``"joint_confidence": [[c x J] x P]`` in [0, 1]).

``joints`` names a skeleton of :mod:`mvgnn.skeletons` (its joint count is ``J``); ``frame``
is the frame's index in the evaluated sequence (for Shelf, 0..300 into the 301 standard
test frames 300..600); ``poses`` are world coordinates in millimetres; ``scores`` one
confidence per pose. A frame with no pose has ``"poses": [], "scores": []``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvgnn.skeletons import SkeletonError, get_skeleton

__all__ = [
    "FramePredictions",
    "Predictions",
    "PredictionsError",
    "read_predictions",
    "write_predictions",
]

UNITS = "mm"


class PredictionsError(ValueError):
    """A predictions file (or the frames to write) that does not fit the layout; the
    message names the file, the frame entry and the field."""


@dataclass(frozen=True)
class FramePredictions:
    """The poses predicted in one frame.

    Args:
        frame: index of the frame in the evaluated sequence (>= 0).
        poses: ``[P, J, 3]`` float64 mm.
        scores: ``[P]`` float64.
        joint_confidence: optional ``[P, J]`` float64 in [0, 1] (e.g. PRG's).
    """

    frame: int
    poses: np.ndarray
    scores: np.ndarray
    joint_confidence: np.ndarray | None = None


@dataclass(frozen=True)
class Predictions:
    """A read ``predictions.json``: skeleton name, units (always mm) and the frames in file
    order."""

    joints: str
    units: str
    frames: tuple[FramePredictions, ...]


def _check_frame(entry: FramePredictions, num_joints: int, where: str) -> FramePredictions:
    frame = entry.frame
    if isinstance(frame, bool) or not isinstance(frame, int | np.integer) or frame < 0:
        raise PredictionsError(f"{where}: field 'frame' is {frame!r}, expected an integer >= 0")
    try:
        poses = np.asarray(entry.poses, dtype=np.float64)
        scores = np.asarray(entry.scores, dtype=np.float64)
    except (TypeError, ValueError):
        raise PredictionsError(
            f"{where}: fields 'poses' and 'scores' must be regular (not ragged) nested lists "
            f"of numbers"
        ) from None
    if poses.size == 0 and poses.ndim < 3:
        poses = poses.reshape(0, num_joints, 3)
    if poses.ndim != 3 or poses.shape[1:] != (num_joints, 3):
        raise PredictionsError(
            f"{where}: field 'poses' has shape {list(poses.shape)}, expected [P, {num_joints}, 3]"
        )
    if scores.ndim != 1 or len(scores) != len(poses):
        raise PredictionsError(
            f"{where}: field 'scores' has shape {list(scores.shape)}, expected [{len(poses)}] "
            f"(one per pose)"
        )
    for name, values in (("poses", poses), ("scores", scores)):
        if not np.isfinite(values).all():
            raise PredictionsError(f"{where}: field {name!r} holds a non-finite number")
    confidence = entry.joint_confidence
    if confidence is not None:
        try:
            confidence = np.asarray(confidence, dtype=np.float64)
        except (TypeError, ValueError):
            raise PredictionsError(
                f"{where}: field 'joint_confidence' must be a regular [P, J] list of numbers"
            ) from None
        if confidence.size == 0:
            confidence = confidence.reshape(0, num_joints)
        if confidence.shape != poses.shape[:2]:
            raise PredictionsError(
                f"{where}: field 'joint_confidence' has shape {list(confidence.shape)}, "
                f"expected {list(poses.shape[:2])}"
            )
        if not ((confidence >= 0) & (confidence <= 1)).all():
            raise PredictionsError(f"{where}: field 'joint_confidence' is outside [0, 1]")
    return FramePredictions(int(frame), poses, scores, confidence)


def _checked_frames(
    frames, num_joints: int, source: str, num_frames: int | None = None
) -> tuple[FramePredictions, ...]:
    checked, seen = [], set()
    for k, entry in enumerate(frames):
        item = _check_frame(entry, num_joints, f"{source}: frames[{k}]")
        if num_frames is not None and item.frame >= num_frames:
            raise PredictionsError(
                f"{source}: frames[{k}]: field 'frame' = {item.frame}, expected < {num_frames} "
                f"(the sequence's frame count)"
            )
        if item.frame in seen:
            raise PredictionsError(
                f"{source}: frames[{k}]: field 'frame' = {item.frame} repeats an earlier entry"
            )
        seen.add(item.frame)
        checked.append(item)
    return tuple(checked)


def _skeleton_joints(joints, source: str) -> int:
    try:
        return get_skeleton(joints).num_joints
    except (SkeletonError, TypeError):
        raise PredictionsError(
            f"{source}: field 'joints' is {joints!r}, expected a skeleton name of mvgnn.skeletons"
        ) from None


def write_predictions(
    path: str | os.PathLike,
    frames: Iterable[FramePredictions],
    joints: str = "shelf14",
) -> Path:
    """Write ``frames`` to ``path`` as ``predictions.json``, atomically.

    The file is written beside ``path`` under a temporary name and renamed over it, so a
    reader never sees half a file. Floats are written with full precision (a round trip
    through :func:`read_predictions` is exact).

    Args:
        frames: the frames, in the order to store them; frame indices must be unique.
        joints: the skeleton name the poses follow.

    Returns:
        the path written.
    """
    path = Path(path)
    source = f"{path} (writing)"
    num_joints = _skeleton_joints(joints, source)
    checked = _checked_frames(frames, num_joints, source)
    document = {
        "joints": joints,
        "units": UNITS,
        "frames": [_frame_document(f) for f in checked],
    }
    fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp makes the file private (0600); give it the mode a plain open() would.
        os.chmod(temp, path.stat().st_mode & 0o777 if path.exists() else 0o666 & ~_umask())
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(document, f, allow_nan=False, separators=(",", ":"))
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(temp, path)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise
    return path


def _frame_document(f: FramePredictions) -> dict:
    entry = {"frame": f.frame, "poses": f.poses.tolist(), "scores": f.scores.tolist()}
    if f.joint_confidence is not None:
        entry["joint_confidence"] = f.joint_confidence.tolist()
    return entry


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _reject_constant(token: str):
    raise ValueError(f"{token} is not a number in this format")


def read_predictions(path: str | os.PathLike, *, num_frames: int | None = None) -> Predictions:
    """Read and validate a ``predictions.json``.

    Every field is checked: ``joints`` a known skeleton, ``units`` ``"mm"``, each frame
    entry an object with an integer ``frame`` >= 0 (unique; below ``num_frames`` when given,
    e.g. 301 for Shelf), ``poses [P, J, 3]`` and ``scores [P]`` of finite numbers. A fault
    raises :class:`PredictionsError` naming the file, the frame entry and the field.
    """
    path = Path(path)
    document = load_poses_json(path, _reject_constant)
    if not isinstance(document, dict):
        raise PredictionsError(f"{path}: top level is {type(document).__name__}, expected object")
    for key in ("joints", "units", "frames"):
        if key not in document:
            raise PredictionsError(f"{path}: missing field {key!r}")
    num_joints = _skeleton_joints(document["joints"], str(path))
    if document["units"] != UNITS:
        raise PredictionsError(f"{path}: field 'units' is {document['units']!r}, expected 'mm'")
    if not isinstance(document["frames"], list):
        raise PredictionsError(f"{path}: field 'frames' is not a list")
    entries = []
    for k, entry in enumerate(document["frames"]):
        where = f"{path}: frames[{k}]"
        if not isinstance(entry, dict):
            raise PredictionsError(f"{where}: is {type(entry).__name__}, expected object")
        for key in ("frame", "poses", "scores"):
            if key not in entry:
                raise PredictionsError(f"{where}: missing field {key!r}")
        _reject_non_numbers(entry["poses"], f"{where}: field 'poses'")
        _reject_non_numbers(entry["scores"], f"{where}: field 'scores'")
        confidence = entry.get("joint_confidence")
        if confidence is not None:
            _reject_non_numbers(confidence, f"{where}: field 'joint_confidence'")
        entries.append(
            FramePredictions(entry["frame"], entry["poses"], entry["scores"], confidence)
        )
    frames = _checked_frames(entries, num_joints, str(path), num_frames)
    return Predictions(document["joints"], UNITS, frames)


def load_poses_json(path: Path, parse_constant):
    """The parsed JSON of a poses / predictions file, through the readers' checks (a regular
    file within ``FILE_LIMITS["poses"]``, at most ``MAX_NESTING`` levels deep: see
    :mod:`mvgnn.data.readers._common`); their faults as :class:`PredictionsError`."""
    from mvgnn.data.readers._common import load_json  # here: the readers import torch
    from mvgnn.data.readers.errors import ReaderError

    try:
        return load_json(path, "poses", parse_constant=parse_constant)
    except ReaderError as err:
        raise PredictionsError(str(err)) from None


def _reject_non_numbers(value, where: str) -> None:
    """numpy would read ``true`` as 1.0 and ``"1"`` as 1.0: refuse anything but numbers."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, list):
            stack.extend(item)
        elif isinstance(item, bool) or not isinstance(item, int | float):
            raise PredictionsError(f"{where}: holds {item!r}, expected numbers")
        elif isinstance(item, float) and not math.isfinite(item):
            raise PredictionsError(f"{where}: holds a non-finite number")
