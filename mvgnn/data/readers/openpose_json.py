"""OpenPose-format JSON folders: OpenPose ``--write_json``, AlphaPose's OpenPose-style output,
Pose2Sim / RTMLib (which write every keypoint into ``pose_keypoints_2d``).

The folder holds one sub-folder per camera (named as the rig's cameras; hidden ones skipped),
each holding one ``*_keypoints.json`` per frame::

    {"version": 1.3,
     "people": [{"pose_keypoints_2d": [x0, y0, c0, x1, y1, c1, ...], ...}, ...]}

* Skeleton: from the number of values a person (:data:`OPENPOSE_VALUES`: 51 coco17, 54
  coco18, 75 body25, 78 halpe26, 399 coco_wholebody133), told from the first files of each
  camera, or named by ``skeleton=``. Face and hand arrays are ignored.
* Frame number: the last run of digits of the name before ``_keypoints.json``
  (``cam0_000000000042_keypoints.json`` -> 42), as an integer; if no file of a camera has
  digits, a file's number is its position in the natural order of the names.
* Values: pixels (x right, y down), score in [0, 1]; scores up to ``max_score`` (default
  :data:`~mvgnn.data.readers.TOOL_MAX_SCORE`: the SimCC heads of RTMPose / RTMW, which
  RTMLib and Pose2Sim run, give scores above 1) are read as 1.
* ``part_candidates`` (OpenPose ``--part_candidates``: every body-part candidate before the
  people were assembled, ``[{"0": [x, y, score, ...], ...}]``), where a file has it, comes
  with the frame (:attr:`~mvgnn.data.readers.DetectionFrame.candidates`): the candidates no
  person took are evidence too.

Only the file index is built by :func:`open_openpose_folder`; each file is read when its
frame is reached.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from mvgnn.data.readers import _common
from mvgnn.data.readers._detection_stream import (
    TOOL_MAX_SCORE,
    DetectionFrame,
    DetectionStream,
    FrameProblem,
    SkeletonChoice,
    ViewData,
    camera_files_stream,
    check_max_score,
    check_skeleton_argument,
    checked_joints,
    has_file_ending,
    numeric,
    stack_people,
    sub_folders,
)
from mvgnn.data.readers.errors import ReaderError
from mvgnn.skeletons import get_skeleton

__all__ = [
    "OPENPOSE_SUFFIX",
    "OPENPOSE_VALUES",
    "is_openpose_folder",
    "open_openpose_folder",
    "write_openpose_folder",
]

OPENPOSE_SUFFIX = "_keypoints.json"
_GLOB = "*" + OPENPOSE_SUFFIX
_FIELD = "pose_keypoints_2d"
#: Values a person in ``pose_keypoints_2d`` -> the skeleton (J joints x (x, y, score)).
OPENPOSE_VALUES = {
    get_skeleton(name).num_joints * 3: name
    for name in ("coco17", "coco18", "body25", "halpe26", "coco_wholebody133")
}


def is_openpose_folder(folder: str | os.PathLike) -> bool:
    """Whether a sub-folder of ``folder`` holds a ``*_keypoints.json`` file."""
    return any(has_file_ending(d, OPENPOSE_SUFFIX) for d in sub_folders(Path(folder)))


def open_openpose_folder(
    folder: str | os.PathLike,
    *,
    skeleton: str | None = None,
    views: Sequence[str] | None = None,
    max_score: float = TOOL_MAX_SCORE,
) -> DetectionStream:
    """The :class:`DetectionStream` of an OpenPose-format folder (see the module docstring).

    Views are the sub-folder names in natural order (``views=`` picks and orders them).
    Raises :class:`ReaderError` for no camera folders, a camera folder with no
    ``*_keypoints.json``, names that repeat a frame number or mix numbered and unnumbered
    files, and cameras of different skeletons.
    """
    check_skeleton_argument(skeleton)
    max_score = check_max_score(max_score)
    folder = Path(folder)
    cameras = {d.name: d for d in sub_folders(folder)}
    if not cameras:
        raise ReaderError(
            f"{folder}: no camera sub-folders; expected one folder per camera holding "
            f"OpenPose's {_GLOB} files"
        )
    return camera_files_stream(
        folder,
        views,
        OPENPOSE_SUFFIX,
        "expected one per frame (OpenPose --write_json output)",
        skeleton,
        _first_count,
        OPENPOSE_VALUES,
        "values",
        lambda path, choice: read_openpose_file(path, choice, max_score),
    )


def load_json(path: Path):
    """One frame's file, parsed (within the limit of a per-frame file)."""
    return _common.load_json(path, "frame")


def _first_count(path: Path) -> int | None:
    """The number of ``pose_keypoints_2d`` values of the file's first person, if any."""
    try:
        data = load_json(path)
    except ReaderError:
        return None
    people = data.get("people") if isinstance(data, Mapping) else None
    for person in people if isinstance(people, list) else ():
        values = person.get(_FIELD) if isinstance(person, Mapping) else None
        if isinstance(values, list) and values:
            return len(values)
    return None


def read_openpose_file(
    path: Path, skeleton: SkeletonChoice, max_score: float = TOOL_MAX_SCORE
) -> np.ndarray | ViewData:
    """One ``*_keypoints.json`` -> ``[P, J, 3]`` float64 people (x px, y px, score), with
    its part candidates (a :class:`~mvgnn.data.readers.ViewData`) where it has them.

    Raises :class:`FrameProblem` for a file that cannot be read as OpenPose's (naming the
    file and the field), :class:`ReaderError` for a person of another skeleton than the one
    detected from the other files.
    """
    try:
        data = load_json(path)
    except ReaderError as err:
        raise FrameProblem(str(err)) from None
    if not isinstance(data, Mapping) or not isinstance(data.get("people"), list):
        raise FrameProblem(f"{path}: 'people': expected an OpenPose object with a list 'people'")
    skel = get_skeleton(skeleton.name)
    people = []
    for p, person in enumerate(data["people"]):
        where = f"{path}: people[{p}]"
        if not isinstance(person, Mapping) or _FIELD not in person:
            raise FrameProblem(f"{where}: missing key {_FIELD!r}")
        flat = numeric(person[_FIELD])
        if flat is None or flat.ndim != 1:
            raise FrameProblem(f"{where}: {_FIELD!r}: expected a flat list of numbers")
        size = skel.num_joints * 3
        if flat.size != size:
            raise skeleton.wrong_count(
                f"{where}: {_FIELD!r}", flat.size, OPENPOSE_VALUES, size, "values"
            )
        people.append(
            checked_joints(
                flat.reshape(skel.num_joints, 3),
                lambda j, where=where: f"{where}: joint {j} ({skel.joints[j]})",
                max_score,
            )
        )
    people = stack_people(people, skel.num_joints)
    if "part_candidates" not in data:
        return people
    return ViewData(people, _part_candidates(data["part_candidates"], path, skel, max_score))


def _part_candidates(value, path: Path, skel, max_score: float) -> tuple[np.ndarray, ...]:
    """OpenPose's ``--part_candidates``: ``[{"0": [x, y, c, ...], ..., "J-1": [...]}]`` ->
    per joint ``[n_j, 3]`` (an empty list, as OpenPose writes when there are none, is
    none)."""
    where = f"{path}: 'part_candidates'"
    if value == []:
        return tuple(np.zeros((0, 3)) for _ in skel.joints)
    if not (isinstance(value, list) and len(value) == 1 and isinstance(value[0], Mapping)):
        raise FrameProblem(f"{where}: expected [{{joint: [x, y, score, ...]}}] (one object)")
    table = value[0]
    out = []
    for j, joint in enumerate(skel.joints):
        flat = numeric(table.get(str(j), []))
        if flat is None or flat.ndim != 1 or flat.size % 3:
            raise FrameProblem(f"{where}[{str(j)!r}]: expected a flat list of x, y, score triples")
        out.append(
            checked_joints(
                flat.reshape(-1, 3),
                lambda k, j=j, joint=joint: f"{where}[{str(j)!r}]: candidate {k} ({joint})",
                max_score,
            )
        )
    return tuple(out)


def write_openpose_folder(
    folder: str | os.PathLike,
    frames: Iterable[DetectionFrame],
    views: Sequence[str],
    *,
    prefix: str = "",
) -> Path:
    """Write ``frames`` as OpenPose ``--write_json`` output: one sub-folder per camera of
    ``views``, one ``<prefix>_<number:012d>_keypoints.json`` per frame that has the camera
    (``people`` -> ``pose_keypoints_2d``; a frame's ``candidates`` -> ``part_candidates``, as
    ``--part_candidates`` writes them). :func:`open_openpose_folder` reads it back.

    The folder is built beside ``folder`` under a temporary name and renamed into place, so
    it is never half-written; an existing ``folder`` is an error.
    """
    import json
    import shutil
    import tempfile

    folder = Path(folder)
    if folder.exists():
        raise ReaderError(f"{folder}: exists; write_openpose_folder writes a new folder")
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        for view in views:
            (staging / view).mkdir()
        for frame in frames:
            for view, people in frame.people.items():
                people = np.asarray(people, dtype=np.float64)
                entry = {
                    "version": 1.3,
                    "people": [
                        {"person_id": [-1], "pose_keypoints_2d": pose.reshape(-1).tolist()}
                        for pose in people
                    ],
                }
                if view in frame.candidates:
                    entry["part_candidates"] = [
                        {
                            str(j): np.asarray(c).reshape(-1).tolist()
                            for j, c in enumerate(frame.candidates[view])
                        }
                    ]
                name = f"{prefix}_{frame.number:012d}{OPENPOSE_SUFFIX}"
                (staging / view / name).write_text(json.dumps(entry), encoding="utf-8")
        staging.rename(folder)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return folder
