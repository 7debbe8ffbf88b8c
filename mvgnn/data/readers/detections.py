"""A user's own 2D detections: the mvgnn detections JSON, OpenPose-format folders and MMPose
predictions, read frame by frame.

:func:`open_detections` opens any of them as a :class:`DetectionStream`: only an index of
(camera, frame number) is built up front, and each frame's files are read when the frame is
reached (a folder of 10,000 frames x 5 cameras is never held in memory). Each
:class:`DetectionFrame` maps a camera name to its people, ``[P, J, 3]`` float64 rows (x px,
y px, score): pixels in that camera's image (x right, y down, the centre of the top-left
pixel at (0, 0)) and a score in [0, 1], 0 for a joint that was not detected (its x, y are
ignored). :func:`read_detections` reads a whole stream into a :class:`DetectionSequence`;
:func:`write_detections` writes the mvgnn JSON.

``path`` is one of:

* a file: the mvgnn detections JSON (below);
* a folder of camera sub-folders of ``*_keypoints.json``: OpenPose ``--write_json``,
  AlphaPose, Pose2Sim / RTMLib (:mod:`~mvgnn.data.readers.openpose_json`);
* a folder of one JSON per camera: MMPose inferencer predictions of videos, or a folder of
  camera sub-folders of per-image JSON: of images (:mod:`~mvgnn.data.readers.mmpose_json`).

Frames are matched across cameras by their **number** (from the file names, MMPose's
``frame_id``, the mvgnn JSON's ``index``), never by position: the frames are the union of
the numbers over the cameras, and a camera with no file for a frame is absent from that
frame (:meth:`DetectionStream.report` says which frames each camera lacks).

**Faults of one file** (broken JSON, a missing field, a person of the wrong size, a NaN, a
score below 0 or above ``max_score``) do not stop the stream: that camera is left out of that
frame and :attr:`DetectionFrame.problems` names the file and the field. Faults of the whole
input raise :class:`ReaderError`: no cameras, a camera with no files, cameras or files of
different skeletons, a frame number held by two files.

**The mvgnn detections JSON** (what we ask users to write; one file for a whole sequence,
read whole when opened; a fault in one view of one frame is a problem of that frame)::

    {"skeleton": "coco17",
     "views": ["cam0", "cam1", "cam2"],
     "fps": 25,
     "frames": [
       {"index": 0,
        "cam0": [[[x, y, score], ...], ...],
        "cam1": [],
        "cam2": [...]},
       ...]}

* ``skeleton``: the joint set of every person, one of :data:`DETECTION_SKELETONS`
  (``coco17``: COCO's 17; ``coco18``: OpenPose's COCO model; ``body25``: OpenPose BODY_25;
  ``halpe26``: Halpe's 26; ``coco_wholebody133``: COCO-WholeBody; ``canonical15``: mvgnn's
  own 15, see :mod:`mvgnn.skeletons`).
* ``views``: the camera names as the calibration (rig) file names them; unique. A view may
  not be called ``"index"`` (that key of a frame is its number).
* ``fps`` (optional): frames per second, a positive number.
* ``frames``: one object per time step. Each view maps to its list of detected people, each
  person a list of ``J`` rows ``[x, y, score]``. A view where no one was detected holds
  ``[]`` or is left out (either way it is an empty ``[0, J, 3]`` in the frame, not absent).
  ``"index"`` (an integer, optional) is the frame's number in the
  user's sequence (default: its position in the list); numbers must be unique, from 0 to
  :data:`~mvgnn.data.readers._detection_stream.MAX_FRAME_NUMBER`.

Scores slightly above 1 are read as 1 up to ``max_score``: by default
:data:`MAX_CLAMPED_SCORE` in the mvgnn JSON (OpenPose writes up to about 1.02),
:data:`TOOL_MAX_SCORE` in the 2D tools' files (RTMPose's SimCC scores are not normalised).
OpenPose's ``--part_candidates`` (every candidate before people were assembled) come with
their frame (:attr:`DetectionFrame.candidates`). Joints outside the image are *not* an error
here (the reader does not know image sizes): :class:`mvgnn.data.user_frames.UserRig` drops
them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mvgnn.data.readers._common import load_json
from mvgnn.data.readers._detection_stream import (
    DETECTION_SKELETONS,
    MAX_CLAMPED_SCORE,
    TOOL_MAX_SCORE,
    DetectionFrame,
    DetectionStream,
    check_max_score,
    check_skeleton_argument,
)
from mvgnn.data.readers.detection_sequence import DetectionSequence
from mvgnn.data.readers.errors import ReaderError
from mvgnn.data.readers.mmpose_json import mmpose_layout, open_mmpose_folder
from mvgnn.data.readers.mvgnn_json import _open_mvgnn_json, write_detections
from mvgnn.data.readers.openpose_json import is_openpose_folder, open_openpose_folder

__all__ = [
    "DETECTION_SKELETONS",
    "MAX_CLAMPED_SCORE",
    "TOOL_MAX_SCORE",
    "DetectionFrame",
    "DetectionSequence",
    "DetectionStream",
    "open_detections",
    "read_detections",
    "read_openpose_folder",
    "write_detections",
]


def open_detections(
    path: str | os.PathLike,
    *,
    skeleton: str | None = None,
    views: Sequence[str] | None = None,
    max_score: float | None = None,
    strict: bool = False,
) -> DetectionStream:
    """Open 2D detections of several cameras as a :class:`DetectionStream` (any format of
    the module docstring, told from ``path``).

    Args:
        path: the mvgnn detections JSON (a file), or a folder: camera sub-folders of
            OpenPose-format ``*_keypoints.json``, one MMPose video JSON per camera, or
            camera sub-folders of MMPose per-image JSON.
        skeleton: the joint set, one of :data:`DETECTION_SKELETONS`; default: the file's
            (mvgnn JSON) or told from the number of values a person. When named, a file of
            another size is a problem of its frame, not an error.
        views: the cameras to read, in this order (default: all, in natural order of their
            names; the mvgnn JSON's in its order).
        max_score: scores in (1, max_score] are read as 1; higher ones are a problem.
            Default: :data:`MAX_CLAMPED_SCORE` for the mvgnn JSON (scores in [0, 1], as it
            documents), :data:`TOOL_MAX_SCORE` for OpenPose-format and MMPose output.
        strict: a fault of one file raises its :class:`ReaderError` when its frame is read,
            instead of leaving that view out of the frame with a problem (default).

    Raises:
        ReaderError: a path of no known format, or a fault of the whole input (naming the
            file and the field): see the module docstring.
        ValueError: a bad ``skeleton`` / ``views`` / ``max_score`` argument.
    """
    check_skeleton_argument(skeleton)
    path = Path(path)
    if max_score is None:
        max_score = TOOL_MAX_SCORE if path.is_dir() else MAX_CLAMPED_SCORE
    max_score = check_max_score(max_score)
    options = {"skeleton": skeleton, "views": views, "max_score": max_score}
    if path.is_dir():
        if is_openpose_folder(path):
            stream = open_openpose_folder(path, **options)
        elif mmpose_layout(path) is not None:
            stream = open_mmpose_folder(path, **options)
        else:
            raise _unknown_folder(path)
    else:
        stream = _open_mvgnn_json(path, load_json(path, "detections"), skeleton, views, max_score)
    stream.strict = bool(strict)
    return stream


def _unknown_folder(path: Path) -> ReaderError:
    return ReaderError(
        f"{path}: no detections found; expected one sub-folder per camera holding "
        "OpenPose's *_keypoints.json files, one MMPose prediction JSON per camera, or one "
        "sub-folder per camera of MMPose per-image JSON files"
    )


def _materialise(stream: DetectionStream) -> DetectionSequence:
    empty = np.zeros((0, stream.num_joints, 3))
    frames, problems = [], []
    for frame in stream:
        problems.extend(frame.problems)
        frames.append([frame.people.get(view, empty) for view in stream.views])
    return DetectionSequence(
        stream.skeleton,
        stream.views,
        frames,
        list(stream.numbers),
        stream.source,
        fps=stream.fps,
        problems=tuple(problems),
    )


def read_detections(
    path: str | os.PathLike,
    *,
    skeleton: str | None = None,
    views: Sequence[str] | None = None,
    strict: bool = True,
    max_score: float | None = None,
) -> DetectionSequence:
    """All frames of :func:`open_detections` ``(path, ...)`` as a :class:`DetectionSequence`
    (``indices``: the frame numbers; a camera with no data for a frame: an empty view).

    ``strict`` (default): the first fault of a single file raises its :class:`ReaderError`
    (naming the file and the field); ``strict=False`` reads such a view as empty and lists
    the faults in :attr:`DetectionSequence.problems`.
    """
    stream = open_detections(
        path, skeleton=skeleton, views=views, max_score=max_score, strict=strict
    )
    return _materialise(stream)


def read_openpose_folder(
    folder: str | os.PathLike,
    *,
    skeleton: str | None = None,
    views: Sequence[str] | None = None,
    strict: bool = True,
    max_score: float = TOOL_MAX_SCORE,
) -> DetectionSequence:
    """An OpenPose-format folder (:mod:`~mvgnn.data.readers.openpose_json`) as a
    :class:`DetectionSequence`; as :func:`read_detections`."""
    stream = open_openpose_folder(folder, skeleton=skeleton, views=views, max_score=max_score)
    stream.strict = bool(strict)
    return _materialise(stream)
