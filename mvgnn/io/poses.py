"""``poses.json``: the 3D people ``mvgnn-infer`` finds in a user's sequence.

Version 2 (written by :class:`PosesWriter`; one frame per line, so a long sequence streams)::

    {"format": "mvgnn-poses", "version": 2,
     "skeleton": "shelf14", "joints": ["right_ankle", ...], "units": "mm",
     "mapping": "canonical15_to_shelf14_4da",
     "fps": 25.0,
     "chain": {"pipeline": "default", "presets": ["default", "realtime_seeded", "realtime"],
               "threshold": 0.5,
               "checkpoints": {"mmg_checkpoint": {"file": "mmg_long.ckpt", "sha256": "..."}, ...},
               "settings": {...}},
     "source": {"detections": "openpose/", "detections_skeleton": "body25", "rig": "calib.json",
                "views": ["0", "1", ...]},
     "frames": [
      {"frame": 300, "views": ["0", "1", "2", "3", "4"],
       "people": [{"id": null, "score": 0.93, "joints": [[x, y, z], null, ...],
                   "confidence": [0.9, 0.0, ...], "unseen": [6]}, ...]},
      ...],
     "summary": {"frames": 301, "empty_frames": 0, ...}}

* ``skeleton`` / ``joints``: the joint set of every pose (:mod:`mvgnn.skeletons`) and its
  joint names; ``mapping``: the registered mapping that made it from the estimators'
  canonical15 (``null`` for canonical15 itself).
* ``frames[k].frame``: the frame's number in the user's sequence (OpenPose's
  ``_<digits>_keypoints.json``, the detections file's ``index``, else its position);
  ``views``: the cameras that had detections in that frame.
* per person: ``id`` (``null`` until a tracker assigns one), ``score`` in [0, 1],
  ``joints`` ``[J]`` world millimetres, ``null`` where the joint was not found (read back as
  NaN), ``confidence`` ``[J]`` in [0, 1] (0 where not found), ``unseen``: the indices of the
  joints no 2D detection showed, estimated from the rest of the body (by PRG).
* ``chain``: what produced the file (the pipeline preset's name and the presets it
  includes, its settings, the clustering threshold used, each checkpoint's file and
  SHA-256); ``source``: the inputs.

Version 1 (``{"joints", "units", "frames": [{"frame", "poses", "scores",
"joint_confidence"}]}``, :mod:`mvgnn.data.predictions`) is still read by :func:`read_poses`.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mvgnn.data.predictions import PredictionsError, load_poses_json, read_predictions
from mvgnn.io.run_folder import writing
from mvgnn.skeletons import SkeletonError, get_skeleton

__all__ = ["FORMAT", "VERSION", "PersonPoses", "PosesFile", "PosesWriter", "read_poses"]

FORMAT = "mvgnn-poses"
VERSION = 2
UNITS = "mm"


@dataclass(frozen=True)
class PersonPoses:
    """The people of one frame of a poses file.

    Attributes:
        frame: the frame's number in the user's sequence.
        views: the cameras that had detections in it (``None`` in version 1 files).
        poses: ``[P, J, 3]`` float64 mm, NaN where a joint was not found.
        scores: ``[P]`` float64.
        confidence: ``[P, J]`` float64 in [0, 1].
        ids: ``[P]`` track ids, ``None`` for a person no tracker has named.
        unseen: ``[P, J]`` bool, the joints no detection showed (estimated from the body).
    """

    frame: int
    views: tuple[str, ...] | None
    poses: np.ndarray
    scores: np.ndarray
    confidence: np.ndarray
    ids: tuple[int | None, ...]
    unseen: np.ndarray | None = None


@dataclass(frozen=True)
class PosesFile:
    """A read poses file: ``version`` (1 or 2), ``skeleton``, ``frames`` in file order, and
    the version 2 metadata (``mapping``, ``fps``, ``chain``, ``source``, ``summary``; empty
    or ``None`` in version 1)."""

    version: int
    skeleton: str
    frames: tuple[PersonPoses, ...]
    mapping: str | None = None
    fps: float | None = None
    chain: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)


def _joint_rows(pose: np.ndarray) -> list:
    return [row.tolist() if np.isfinite(row).all() else None for row in pose]


class PosesWriter:
    """Writes a version 2 poses file frame by frame, atomically.

    The frames go to a temporary file beside ``path`` as they come; :meth:`close` adds the
    summary and renames it over ``path``, so a reader never sees half a file and a run that
    fails leaves any earlier ``path`` as it was (:meth:`abort`, or leaving a ``with`` block by
    an exception, removes the temporary file). Use as a context manager.

    Args:
        path: the file to write.
        skeleton: the poses' joint set.
        header: the other top-level fields (``mapping``, ``fps``, ``chain``, ``source``),
            plain JSON values.
    """

    def __init__(self, path: str | os.PathLike, skeleton: str, header: Mapping):
        self.path = Path(path)
        self.skeleton = get_skeleton(skeleton)
        self.frames = 0
        self._last: int | None = None
        fd, temp = tempfile.mkstemp(
            prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent
        )
        self._temp = Path(temp)
        self._file = os.fdopen(fd, "w", encoding="utf-8")
        head = {
            "format": FORMAT,
            "version": VERSION,
            "skeleton": self.skeleton.name,
            "joints": list(self.skeleton.joints),
            "units": UNITS,
            **dict(header),
        }
        text = json.dumps(head, allow_nan=False)
        self._file.write(text[:-1] + ',\n "frames": [')

    def write(
        self,
        frame: int,
        views: Sequence[str],
        poses: np.ndarray,
        scores: np.ndarray,
        confidence: np.ndarray,
        ids: Sequence[int | None] | None = None,
        unseen: np.ndarray | None = None,
    ) -> None:
        """Append one frame: ``poses [P, J, 3]`` mm (NaN: not found), ``scores [P]``,
        ``confidence [P, J]``, optional ``ids [P]`` and ``unseen [P, J]`` bool (joints no
        detection showed, estimated from the rest of the body); frame numbers must
        increase."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, self.skeleton.num_joints, 3)
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        confidence = np.asarray(confidence, dtype=np.float64).reshape(poses.shape[:2])
        ids = [None] * len(poses) if ids is None else list(ids)
        if not (len(scores) == len(ids) == len(poses)):
            raise ValueError(
                f"PosesWriter: frame {frame}: {len(poses)} poses, {len(scores)} scores, "
                f"{len(ids)} ids"
            )
        if self._last is not None and frame <= self._last:
            raise ValueError(f"PosesWriter: frame {frame} after frame {self._last}")
        unseen = np.zeros(poses.shape[:2], dtype=bool) if unseen is None else unseen
        unseen = np.asarray(unseen, dtype=bool).reshape(poses.shape[:2])
        people = [
            {
                "id": None if i is None else int(i),
                "score": float(s),
                "joints": _joint_rows(p),
                "confidence": c.tolist(),
                "unseen": np.flatnonzero(u).tolist(),
            }
            for i, s, p, c, u in zip(ids, scores, poses, confidence, unseen, strict=True)
        ]
        entry = {"frame": int(frame), "views": [str(v) for v in views], "people": people}
        with writing(self.path):
            self._file.write(("\n  " if self.frames == 0 else ",\n  ") + json.dumps(entry))
        self.frames += 1
        self._last = int(frame)

    def close(self, summary: Mapping | None = None) -> Path:
        """End the file with ``summary`` and move it into place; returns the path."""
        with writing(self.path):
            self._file.write('\n ],\n "summary": ' + json.dumps(dict(summary or {})) + "}\n")
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
        mask = os.umask(0o022)
        os.umask(mask)
        os.chmod(self._temp, 0o666 & ~mask)  # mkstemp's file is private (0600)
        os.replace(self._temp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the temporary file; ``path`` stays as it was."""
        if not self._file.closed:
            try:
                self._file.close()
            except OSError:  # flushing what the failed write left: the file goes anyway
                pass
        self._temp.unlink(missing_ok=True)

    def __enter__(self) -> PosesWriter:
        return self

    def __exit__(self, kind, error, trace) -> None:
        if kind is not None or not self._file.closed:
            self.abort()


# --- reading ------------------------------------------------------------------------------------
def _fail(path, message: str):
    raise PredictionsError(f"{path}: {message}")


def _number(value, where: str, path) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        _fail(path, f"{where}: {value!r}, expected a finite number")
    return float(value)


def _person(entry, num_joints: int, where: str, path) -> tuple:
    if not isinstance(entry, dict):
        _fail(path, f"{where}: expected an object {{id, score, joints, confidence}}")
    for key in ("score", "joints", "confidence"):
        if key not in entry:
            _fail(path, f"{where}: missing field {key!r}")
    pid = entry.get("id")
    if pid is not None and (isinstance(pid, bool) or not isinstance(pid, int)):
        _fail(path, f"{where}: field 'id' is {pid!r}, expected an integer or null")
    score = _number(entry["score"], f"{where}: field 'score'", path)
    joints, confidence = entry["joints"], entry["confidence"]
    if not isinstance(joints, list) or len(joints) != num_joints:
        _fail(path, f"{where}: field 'joints': expected a list of {num_joints} [x, y, z] or null")
    if not isinstance(confidence, list) or len(confidence) != num_joints:
        _fail(path, f"{where}: field 'confidence': expected a list of {num_joints} numbers")
    pose = np.full((num_joints, 3), np.nan)
    for j, row in enumerate(joints):
        if row is None:
            continue
        if not isinstance(row, list) or len(row) != 3:
            _fail(path, f"{where}: field 'joints'[{j}]: expected [x, y, z] or null")
        pose[j] = [_number(v, f"{where}: field 'joints'[{j}]", path) for v in row]
    conf = np.array([_number(c, f"{where}: field 'confidence'", path) for c in confidence])
    if ((conf < 0) | (conf > 1)).any():
        _fail(path, f"{where}: field 'confidence' is outside [0, 1]")
    unseen = np.zeros(num_joints, dtype=bool)
    listed = entry.get("unseen", [])
    if not isinstance(listed, list) or not all(
        isinstance(j, int) and not isinstance(j, bool) and 0 <= j < num_joints for j in listed
    ):
        _fail(
            path, f"{where}: field 'unseen': expected a list of joint indices 0..{num_joints - 1}"
        )
    unseen[listed] = True
    return pid, score, pose, conf, unseen


def _frame_people(number: int, views, people: list[tuple], num_joints: int) -> PersonPoses:
    """A frame of ``people`` (``_person`` tuples: id, score, pose, confidence, unseen)."""

    def stacked(k: int, shape: tuple, dtype=np.float64) -> np.ndarray:
        return np.stack([p[k] for p in people]) if people else np.zeros(shape, dtype=dtype)

    return PersonPoses(
        frame=number,
        views=None if views is None else tuple(views),
        poses=stacked(2, (0, num_joints, 3)),
        scores=np.array([p[1] for p in people], dtype=np.float64),
        confidence=stacked(3, (0, num_joints)),
        ids=tuple(p[0] for p in people),
        unseen=stacked(4, (0, num_joints), bool),
    )


def _read_v2(document: dict, path) -> PosesFile:
    for key in ("skeleton", "units", "frames"):
        if key not in document:
            _fail(path, f"missing field {key!r}")
    try:
        skeleton = get_skeleton(document["skeleton"])
    except (SkeletonError, TypeError):
        _fail(path, f"field 'skeleton' is {document['skeleton']!r}, expected a skeleton name")
    if document["units"] != UNITS:
        _fail(path, f"field 'units' is {document['units']!r}, expected 'mm'")
    if not isinstance(document["frames"], list):
        _fail(path, "field 'frames' is not a list")
    frames, last = [], None
    for k, entry in enumerate(document["frames"]):
        where = f"frames[{k}]"
        if not isinstance(entry, dict) or "frame" not in entry or "people" not in entry:
            _fail(path, f"{where}: expected an object {{frame, views, people}}")
        number = entry["frame"]
        if isinstance(number, bool) or not isinstance(number, int):
            _fail(path, f"{where}: field 'frame' is {number!r}, expected an integer")
        if last is not None and number <= last:
            _fail(path, f"{where}: field 'frame' = {number} after {last}, expected increasing")
        last = number
        views = entry.get("views")
        if views is not None and not (
            isinstance(views, list) and all(isinstance(v, str) for v in views)
        ):
            _fail(path, f"{where}: field 'views' is not a list of camera names")
        if not isinstance(entry["people"], list):
            _fail(path, f"{where}: field 'people' is not a list")
        people = [
            _person(p, skeleton.num_joints, f"{where}: people[{i}]", path)
            for i, p in enumerate(entry["people"])
        ]
        frames.append(_frame_people(number, views, people, skeleton.num_joints))
    fps = document.get("fps")
    if fps is not None:
        fps = _number(fps, "field 'fps'", path)
    return PosesFile(
        version=VERSION,
        skeleton=skeleton.name,
        frames=tuple(frames),
        mapping=document.get("mapping"),
        fps=fps,
        chain=dict(document.get("chain") or {}),
        source=dict(document.get("source") or {}),
        summary=dict(document.get("summary") or {}),
    )


def _reject_constant(token: str):
    raise ValueError(f"{token} is not a number in this format (missing joints are null)")


def read_poses(path: str | os.PathLike) -> PosesFile:
    """Read a poses file of version 2 (:class:`PosesWriter`) or 1
    (:func:`mvgnn.data.predictions.read_predictions`), checking every field; a fault raises
    :class:`~mvgnn.data.predictions.PredictionsError` naming the file, the entry and the
    field."""
    path = Path(path)
    document = load_poses_json(path, _reject_constant)
    if not isinstance(document, dict):
        _fail(path, f"top level is {type(document).__name__}, expected an object")
    version = document.get("version", 1)
    if version == VERSION:
        if document.get("format") != FORMAT:
            _fail(path, f"field 'format' is {document.get('format')!r}, expected {FORMAT!r}")
        return _read_v2(document, path)
    if version != 1:
        _fail(path, f"field 'version' is {version!r}, expected 1 or {VERSION}")
    old = read_predictions(path)
    num_joints = get_skeleton(old.joints).num_joints
    frames = tuple(
        PersonPoses(
            frame=f.frame,
            views=None,
            poses=f.poses,
            scores=f.scores,
            confidence=(
                np.ones(f.poses.shape[:2]) if f.joint_confidence is None else f.joint_confidence
            ).reshape(-1, num_joints),
            ids=(None,) * len(f.poses),
        )
        for f in old.frames
    )
    return PosesFile(version=1, skeleton=old.joints, frames=frames)
