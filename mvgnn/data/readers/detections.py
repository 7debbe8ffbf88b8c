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

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvgnn.data.readers._common import load_json, write_text_atomically
from mvgnn.data.readers._detection_stream import (
    DETECTION_SKELETONS,
    MAX_CLAMPED_SCORE,
    TOOL_MAX_SCORE,
    DetectionFrame,
    DetectionStream,
    FrameProblem,
    check_frame_number,
    check_max_score,
    check_skeleton_argument,
    checked_joints,
    is_number,
    numeric,
    preparsed,
    select_views,
    short,
    stack_people,
)
from mvgnn.data.readers.errors import ReaderError
from mvgnn.data.readers.mmpose_json import (
    is_mmpose_image,
    is_mmpose_video,
    mmpose_layout,
    open_mmpose_folder,
)
from mvgnn.data.readers.openpose_json import is_openpose_folder, open_openpose_folder
from mvgnn.skeletons import get_skeleton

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

_INDEX_KEY = "index"


def _num_joints(skeleton: str) -> int:
    return get_skeleton(skeleton).num_joints


@dataclass(frozen=True, eq=False)
class DetectionSequence:
    """2D people detected in a multi-view sequence, frame by frame and view by view.

    Attributes:
        skeleton: the joint set of every person, one of :data:`DETECTION_SKELETONS`.
        views: the camera names, unique.
        frames: per frame, per view in ``views`` order, an array ``[P_v, J, 3]`` float64 of
            (x px, y px, score in [0, 1]); score 0 marks a joint that was not detected. A
            view with no data for a frame holds an empty ``[0, J, 3]``.
        indices: per frame its number in the user's sequence, unique.
        source: where it came from (a path), named in error messages.
        fps: frames per second, if known.
        problems: the faults of single files that were read as empty views
            (``read_detections(..., strict=False)``), one line each.

    The constructor checks the shapes and values (``ValueError``) and stores the arrays as
    float64 ``[P_v, J, 3]`` (an empty view may be given as any empty array).
    """

    skeleton: str
    views: list[str]
    frames: list[list[np.ndarray]]
    indices: list[int]
    source: str = "detections"
    fps: float | None = None
    problems: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        where = f"DetectionSequence ({self.source})"
        if self.skeleton not in DETECTION_SKELETONS:
            raise ValueError(
                f"{where}: skeleton {self.skeleton!r}, expected one of {DETECTION_SKELETONS}"
            )
        views = [str(v) for v in self.views]
        if len(set(views)) != len(views):
            raise ValueError(f"{where}: views {views} are not unique")
        indices = [int(i) for i in self.indices]
        if len(indices) != len(self.frames):
            raise ValueError(f"{where}: {len(indices)} indices for {len(self.frames)} frames")
        if len(set(indices)) != len(indices):
            raise ValueError(f"{where}: indices are not unique")
        if self.fps is not None and not (is_number(self.fps) and 0 < self.fps < math.inf):
            raise ValueError(f"{where}: fps {self.fps!r}, expected a positive number or None")
        frames = [
            self._checked_frame(f, frame, views, where) for f, frame in enumerate(self.frames)
        ]
        # Frozen: normalised copies are stored the way dataclasses document for __post_init__.
        object.__setattr__(self, "views", views)
        object.__setattr__(self, "indices", indices)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "problems", tuple(str(p) for p in self.problems))

    def _checked_frame(self, f: int, frame, views: list[str], where: str) -> list[np.ndarray]:
        num_joints = _num_joints(self.skeleton)
        if len(frame) != len(views):
            raise ValueError(f"{where}: frames[{f}] has {len(frame)} views, expected {len(views)}")
        arrays = []
        for view, people in zip(views, frame, strict=True):
            people = np.asarray(people, dtype=np.float64)
            if people.size == 0:
                people = people.reshape(0, num_joints, 3)
            if people.ndim != 3 or people.shape[1:] != (num_joints, 3):
                raise ValueError(
                    f"{where}: frames[{f}][{view!r}] has shape {people.shape}, expected "
                    f"[P, {num_joints}, 3] ({self.skeleton} x px, y px, score)"
                )
            if not np.isfinite(people).all():
                raise ValueError(f"{where}: frames[{f}][{view!r}] has a NaN or inf value")
            scores = people[..., 2]
            if scores.size and (scores.min() < 0 or scores.max() > 1):
                raise ValueError(f"{where}: frames[{f}][{view!r}] has a score outside [0, 1]")
            arrays.append(people)
        return arrays

    @property
    def num_joints(self) -> int:
        return _num_joints(self.skeleton)

    def __len__(self) -> int:
        return len(self.frames)


# --- the mvgnn JSON ---------------------------------------------------------------------------
def _parse_person(person, where: str, skeleton: str, max_score: float) -> np.ndarray:
    """One person of the mvgnn JSON, ``J`` rows ``[x, y, score]`` -> ``[J, 3]`` float64;
    :class:`FrameProblem` naming the field for anything else."""
    skel = get_skeleton(skeleton)
    num_joints = skel.num_joints

    def joint(j: int) -> str:
        return f"{where}[{j}] ({skel.joints[j]})"

    array = numeric(person)
    if array is None or array.shape != (num_joints, 3):
        if not isinstance(person, list):
            raise FrameProblem(
                f"{where}: expected a list of {num_joints} rows [x, y, score] ({skeleton}), "
                f"got {short(person)}"
            )
        if len(person) != num_joints:
            raise FrameProblem(f"{where}: {len(person)} joints, expected {num_joints} ({skeleton})")
        for j, row in enumerate(person):
            if not (isinstance(row, list) and len(row) == 3 and all(map(is_number, row))):
                raise FrameProblem(
                    f"{joint(j)}: expected 3 numbers [x, y, score], got {short(row)}"
                )
        raise FrameProblem(f"{where}: expected {num_joints} rows of 3 numbers")
    return checked_joints(array, joint, max_score)


def _parse_view(people, where: str, skeleton: str, max_score: float) -> np.ndarray | str:
    """The people of one view of one frame ``[P, J, 3]``, or the message of its fault."""
    try:
        if not isinstance(people, list):
            raise FrameProblem(f"{where}: expected a list of people, got {short(people)}")
        rows = [
            _parse_person(person, f"{where}[{p}]", skeleton, max_score)
            for p, person in enumerate(people)
        ]
    except FrameProblem as err:
        return str(err)
    return stack_people(rows, _num_joints(skeleton))


def _parse_views(data: Mapping, path) -> list[str]:
    views = data["views"]
    if not isinstance(views, list) or not views:
        raise ReaderError(f"{path}: 'views': expected a non-empty list of camera names")
    for i, name in enumerate(views):
        if not isinstance(name, str) or not name:
            raise ReaderError(f"{path}: 'views'[{i}]: expected a camera name, got {short(name)}")
        if name == _INDEX_KEY:
            raise ReaderError(
                f"{path}: 'views'[{i}]: {_INDEX_KEY!r} is reserved (a frame's index), rename "
                "the camera"
            )
    seen = set()
    for name in views:
        if name in seen:
            raise ReaderError(f"{path}: 'views': camera {name!r} repeats, expected unique names")
        seen.add(name)
    return views


def _parse_header(data, path: Path, skeleton: str | None) -> tuple[str, list[str], float | None]:
    """(skeleton, views, fps) of the mvgnn JSON, checked."""
    if isinstance(data, Mapping) and "people" in data and "skeleton" not in data:
        raise ReaderError(
            f"{path}: this looks like one OpenPose *_keypoints.json file; pass the folder "
            "holding one sub-folder per camera instead (or write the mvgnn detections JSON)"
        )
    if is_mmpose_video(data):
        raise ReaderError(
            f"{path}: this is one camera's MMPose predictions (a list of frame_id / instances); "
            "pass the folder holding one such JSON per camera, each named as its camera"
        )
    if is_mmpose_image(data):
        raise ReaderError(
            f"{path}: this is one image's MMPose predictions (a list of instances); pass the "
            "folder holding one sub-folder per camera of such files, one file per frame"
        )
    if not isinstance(data, Mapping):
        raise ReaderError(
            f"{path}: expected a JSON object {{'skeleton', 'views', 'frames'}} (mvgnn detections)"
        )
    for key in ("skeleton", "views", "frames"):
        if key not in data:
            raise ReaderError(f"{path}: missing key {key!r} (mvgnn detections JSON)")
    declared = data["skeleton"]
    if declared not in DETECTION_SKELETONS:
        raise ReaderError(
            f"{path}: 'skeleton': {short(declared)} is not known, expected one of "
            f"{', '.join(DETECTION_SKELETONS)}"
        )
    if skeleton is not None and declared != skeleton:
        raise ReaderError(
            f"{path}: 'skeleton': {declared!r}, but skeleton={skeleton!r} was asked for"
        )
    fps = data.get("fps")
    if fps is not None and not (is_number(fps) and 0 < fps < math.inf):
        raise ReaderError(f"{path}: 'fps': expected a positive number, got {short(fps)}")
    return declared, _parse_views(data, path), None if fps is None else float(fps)


def _open_mvgnn_json(
    path: Path, data, skeleton: str | None, views: Sequence[str] | None, max_score: float
) -> DetectionStream:
    """The mvgnn JSON (parsed ``data``) as a stream: the structure is checked now (a
    :class:`ReaderError`), each view's people parsed now, their faults kept as problems."""
    skeleton, all_views, fps = _parse_header(data, path, skeleton)
    chosen = select_views(all_views, views, path)
    entries = data["frames"]
    if not isinstance(entries, list) or not entries:
        raise ReaderError(
            f"{path}: 'frames': expected a non-empty list of frames, got {short(entries)}"
        )
    index: dict[str, dict[int, np.ndarray | str]] = {view: {} for view in chosen}
    seen: dict[int, int] = {}
    for f, entry in enumerate(entries):
        where = f"{path}: frames[{f}]"
        if not isinstance(entry, Mapping):
            raise ReaderError(f"{where}: expected an object {{view: people}}, got {short(entry)}")
        unknown = [key for key in entry if key != _INDEX_KEY and key not in all_views]
        if unknown:
            raise ReaderError(f"{where}: view {unknown[0]!r} is not in 'views' {all_views}")
        number = entry.get(_INDEX_KEY, f)
        if not isinstance(number, int) or isinstance(number, bool):
            raise ReaderError(f"{where}['index']: expected an integer, got {short(number)}")
        check_frame_number(number, f"{where}['index']")
        if number in seen:
            raise ReaderError(
                f"{where}['index']: {number} repeats frames[{seen[number]}], expected unique "
                "indices"
            )
        seen[number] = f
        for view in chosen:
            people = entry.get(view, [])
            index[view][number] = _parse_view(people, f"{where}[{view!r}]", skeleton, max_score)
    return DetectionStream(skeleton, chosen, index, preparsed, source=path, fps=fps)


# --- opening ----------------------------------------------------------------------------------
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


# --- writing ----------------------------------------------------------------------------------
def write_detections(path: str | os.PathLike, sequence: DetectionSequence) -> Path:
    """Write ``sequence`` as the mvgnn detections JSON (any of :data:`DETECTION_SKELETONS`,
    with its ``fps`` if known); :func:`read_detections` reads it back exactly (float64
    values are written as their shortest round-tripping decimals).

    One frame per line. The file is replaced atomically (a temporary file in the same folder,
    then ``os.replace``), so a reader never sees a half-written file.
    """
    if not isinstance(sequence, DetectionSequence):
        raise ValueError(
            f"write_detections: sequence is a {type(sequence).__name__}, expected a "
            "DetectionSequence"
        )
    path = Path(path)
    lines = [
        "{" + f'"skeleton": {json.dumps(sequence.skeleton)},',
        f' "views": {json.dumps(sequence.views)},',
    ]
    if sequence.fps is not None:
        lines.append(f' "fps": {json.dumps(sequence.fps)},')
    lines.append(' "frames": [')
    for f, (index, frame) in enumerate(zip(sequence.indices, sequence.frames, strict=True)):
        entry = {_INDEX_KEY: index} | {
            view: people.tolist() for view, people in zip(sequence.views, frame, strict=True)
        }
        comma = "," if f + 1 < len(sequence.frames) else ""
        lines.append("  " + json.dumps(entry, allow_nan=False) + comma)
    lines.append("]}")
    return write_text_atomically(path, "\n".join(lines) + "\n")
