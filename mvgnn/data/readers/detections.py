"""A user's own 2D detections: the mvgnn detections JSON and OpenPose ``--write_json`` folders.

:func:`read_detections` reads either into a :class:`DetectionSequence` (top-down people, per
frame and view); :func:`write_detections` writes the mvgnn JSON.

**The mvgnn detections JSON** (what we ask users to write; one file for a whole sequence)::

    {"skeleton": "coco17",
     "views": ["cam0", "cam1", "cam2"],
     "frames": [
       {"index": 0,
        "cam0": [[[x, y, score], ...], ...],
        "cam1": [],
        "cam2": [...]},
       ...]}

* ``skeleton``: the joint set of every person, one of :data:`DETECTION_SKELETONS`
  (``coco17``: 17 joints in COCO order; ``body25``: OpenPose BODY_25, 25 joints;
  ``canonical15``: mvgnn's own 15, see :mod:`mvgnn.skeletons`).
* ``views``: the camera names as the calibration (rig) file names them; unique. A view may
  not be called ``"index"`` (that key of a frame is its index).
* ``frames``: one object per time step. Each view maps to its list of detected people, each
  person a list of ``J`` rows ``[x, y, score]``: pixels in that camera's image (x right, y
  down, the centre of the top-left pixel at (0, 0)) and a score in [0, 1]. A joint that was
  not detected has score 0 (its x, y are ignored). A view where no one was detected holds
  ``[]`` or is left out. ``"index"`` (an integer, optional) is the frame's number in the
  user's sequence (default: its position in the list); indices must be unique.

Scores slightly above 1 (OpenPose writes up to about 1.02) are clamped to 1 up to
:data:`MAX_CLAMPED_SCORE`; higher ones are an error, as are negative scores, NaN or infinite
values. Joints outside the image are *not* an error here (the reader does not know image
sizes): :func:`mvgnn.data.user_frames.load_user_frames` drops them.

**OpenPose folders**: ``path`` is a folder with one sub-folder per camera (named as the rig's
cameras), each holding OpenPose's ``*_keypoints.json`` (``{"people": [{"pose_keypoints_2d":
[x0, y0, c0, x1, ...]}, ...]}``, 75 numbers per person for BODY_25). Frame ``f`` is the
``f``-th file of each view, sorted by name (OpenPose zero-pads its frame numbers); every view
must hold the same number of files. OpenPose's COCO-18 model (54 numbers a person) is not
supported.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvgnn.data.readers._common import load_json, write_text_atomically
from mvgnn.data.readers.errors import ReaderError
from mvgnn.skeletons import get_skeleton

__all__ = [
    "DETECTION_SKELETONS",
    "MAX_CLAMPED_SCORE",
    "DetectionSequence",
    "read_detections",
    "read_openpose_folder",
    "write_detections",
]

#: The joint sets a detections file may use.
DETECTION_SKELETONS = ("coco17", "body25", "canonical15")
#: Scores in (1, MAX_CLAMPED_SCORE] are read as 1 (OpenPose's exceed 1 slightly).
MAX_CLAMPED_SCORE = 1.05
_INDEX_KEY = "index"
_OPENPOSE_GLOB = "*_keypoints.json"
_OPENPOSE_COCO18_VALUES = 54
_OPENPOSE_FRAME = re.compile(r"(\d+)_keypoints\.json$")


def _num_joints(skeleton: str) -> int:
    return get_skeleton(skeleton).num_joints


@dataclass(frozen=True, eq=False)
class DetectionSequence:
    """2D people detected in a multi-view sequence, frame by frame and view by view.

    Attributes:
        skeleton: the joint set of every person, one of :data:`DETECTION_SKELETONS`.
        views: the camera names, unique.
        frames: per frame, per view in ``views`` order, an array ``[P_v, J, 3]`` float64 of
            (x px, y px, score in [0, 1]); score 0 marks a joint that was not detected.
        indices: per frame its index in the user's sequence, unique.
        source: where it came from (a path), named in error messages.

    The constructor checks the shapes and values (``ValueError``) and stores the arrays as
    float64 ``[P_v, J, 3]`` (an empty view may be given as any empty array).
    """

    skeleton: str
    views: list[str]
    frames: list[list[np.ndarray]]
    indices: list[int]
    source: str = "detections"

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
        num_joints = _num_joints(self.skeleton)
        frames = []
        for f, frame in enumerate(self.frames):
            if len(frame) != len(views):
                raise ValueError(
                    f"{where}: frames[{f}] has {len(frame)} views, expected {len(views)}"
                )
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
            frames.append(arrays)
        # Frozen: normalised copies are stored the way dataclasses document for __post_init__.
        object.__setattr__(self, "views", views)
        object.__setattr__(self, "indices", indices)
        object.__setattr__(self, "frames", frames)

    @property
    def num_joints(self) -> int:
        return _num_joints(self.skeleton)

    def __len__(self) -> int:
        return len(self.frames)


# --- values -----------------------------------------------------------------------------------
def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _short(value) -> str:
    text = json.dumps(value) if _jsonable(value) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _jsonable(value) -> bool:
    try:
        json.dumps(value)
    except (TypeError, ValueError):
        return False
    return True


def _checked_joints(joints: np.ndarray, where) -> np.ndarray:
    """``joints [J, 3]`` checked for finite values and scores in [0, MAX_CLAMPED_SCORE],
    scores above 1 clamped; ``where(j)`` names joint ``j`` in messages."""
    bad = ~np.isfinite(joints).all(axis=1)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ReaderError(f"{where(j)}: a NaN or infinite value, expected finite numbers")
    scores = joints[:, 2]
    bad = (scores < 0) | (scores > MAX_CLAMPED_SCORE)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ReaderError(
            f"{where(j)}: score {scores[j]:g}, expected in [0, 1] (0 = not detected; up to "
            f"{MAX_CLAMPED_SCORE} is read as 1)"
        )
    joints[:, 2] = np.minimum(scores, 1.0)
    return joints


def _numeric(value) -> np.ndarray | None:
    """``value`` as a float64 array if it is a rectangular nest of numbers, else ``None``."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if array.dtype.kind not in "iuf":
        return None
    return array.astype(np.float64)


def _parse_person(person, where: str, skeleton: str) -> np.ndarray:
    """One person of the mvgnn JSON, ``J`` rows ``[x, y, score]`` -> ``[J, 3]`` float64."""
    skel = get_skeleton(skeleton)
    num_joints = skel.num_joints

    def joint(j: int) -> str:
        return f"{where}[{j}] ({skel.joints[j]})"

    array = _numeric(person)
    if array is None or array.shape != (num_joints, 3):
        if not isinstance(person, list):
            raise ReaderError(
                f"{where}: expected a list of {num_joints} rows [x, y, score] ({skeleton}), "
                f"got {_short(person)}"
            )
        if len(person) != num_joints:
            raise ReaderError(f"{where}: {len(person)} joints, expected {num_joints} ({skeleton})")
        for j, row in enumerate(person):
            if not (isinstance(row, list) and len(row) == 3 and all(map(_is_number, row))):
                raise ReaderError(
                    f"{joint(j)}: expected 3 numbers [x, y, score], got {_short(row)}"
                )
        raise ReaderError(f"{where}: expected {num_joints} rows of 3 numbers")
    return _checked_joints(array, joint)


# --- the mvgnn JSON ---------------------------------------------------------------------------
def _parse_views(data: Mapping, path) -> list[str]:
    views = data["views"]
    if not isinstance(views, list) or not views:
        raise ReaderError(f"{path}: 'views': expected a non-empty list of camera names")
    for i, name in enumerate(views):
        if not isinstance(name, str) or not name:
            raise ReaderError(f"{path}: 'views'[{i}]: expected a camera name, got {_short(name)}")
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


def _read_mvgnn_json(path: Path) -> DetectionSequence:
    data = load_json(path)
    if isinstance(data, Mapping) and "people" in data and "skeleton" not in data:
        raise ReaderError(
            f"{path}: this looks like one OpenPose *_keypoints.json file; pass the folder "
            "holding one sub-folder per camera instead (or write the mvgnn detections JSON)"
        )
    if not isinstance(data, Mapping):
        raise ReaderError(
            f"{path}: expected a JSON object {{'skeleton', 'views', 'frames'}} (mvgnn detections)"
        )
    for key in ("skeleton", "views", "frames"):
        if key not in data:
            raise ReaderError(f"{path}: missing key {key!r} (mvgnn detections JSON)")
    skeleton = data["skeleton"]
    if skeleton not in DETECTION_SKELETONS:
        raise ReaderError(
            f"{path}: 'skeleton': {_short(skeleton)} is not known, expected one of "
            f"{', '.join(DETECTION_SKELETONS)}"
        )
    views = _parse_views(data, path)
    entries = data["frames"]
    if not isinstance(entries, list) or not entries:
        raise ReaderError(
            f"{path}: 'frames': expected a non-empty list of frames, got {_short(entries)}"
        )
    num_joints = _num_joints(skeleton)
    frames, indices = [], []
    for f, entry in enumerate(entries):
        where = f"{path}: frames[{f}]"
        if not isinstance(entry, Mapping):
            raise ReaderError(f"{where}: expected an object {{view: people}}, got {_short(entry)}")
        unknown = [key for key in entry if key != _INDEX_KEY and key not in views]
        if unknown:
            raise ReaderError(f"{where}: view {unknown[0]!r} is not in 'views' {views}")
        index = entry.get(_INDEX_KEY, f)
        if not isinstance(index, int) or isinstance(index, bool):
            raise ReaderError(f"{where}['index']: expected an integer, got {_short(index)}")
        per_view = []
        for view in views:
            people = entry.get(view, [])
            if not isinstance(people, list):
                raise ReaderError(
                    f"{where}[{view!r}]: expected a list of people, got {_short(people)}"
                )
            rows = [
                _parse_person(person, f"{where}[{view!r}][{p}]", skeleton)
                for p, person in enumerate(people)
            ]
            per_view.append(np.stack(rows) if rows else np.zeros((0, num_joints, 3)))
        frames.append(per_view)
        indices.append(index)
    seen: dict[int, int] = {}
    for f, index in enumerate(indices):
        if index in seen:
            raise ReaderError(
                f"{path}: frames[{f}]['index']: {index} repeats frames[{seen[index]}], "
                "expected unique indices"
            )
        seen[index] = f
    return DetectionSequence(skeleton, views, frames, indices, str(path))


# --- OpenPose folders -------------------------------------------------------------------------
def _parse_openpose_file(path: Path) -> np.ndarray:
    """One OpenPose ``*_keypoints.json`` -> ``[P, 25, 3]`` BODY_25 people."""
    body25 = get_skeleton("body25")
    data = load_json(path)
    if not isinstance(data, Mapping) or not isinstance(data.get("people"), list):
        raise ReaderError(f"{path}: expected an OpenPose object with a list 'people'")
    people = []
    size = body25.num_joints * 3
    for p, person in enumerate(data["people"]):
        where = f"{path}: people[{p}]"
        if not isinstance(person, Mapping) or "pose_keypoints_2d" not in person:
            raise ReaderError(f"{where}: missing key 'pose_keypoints_2d'")
        values = person["pose_keypoints_2d"]
        flat = _numeric(values)
        if flat is None or flat.ndim != 1:
            raise ReaderError(f"{where}: 'pose_keypoints_2d': expected a flat list of numbers")
        if flat.size == _OPENPOSE_COCO18_VALUES:
            raise ReaderError(
                f"{where}: 'pose_keypoints_2d' has 54 values: OpenPose's COCO-18 model, which "
                "is not supported; run OpenPose with its default BODY_25 model (75 values)"
            )
        if flat.size != size:
            raise ReaderError(
                f"{where}: 'pose_keypoints_2d' has {flat.size} values, expected {size} "
                "(BODY_25: 25 joints x (x, y, score))"
            )
        people.append(
            _checked_joints(
                flat.reshape(body25.num_joints, 3),
                lambda j, where=where: f"{where}: joint {j} ({body25.joints[j]})",
            )
        )
    return np.stack(people) if people else np.zeros((0, body25.num_joints, 3))


def _missing_frames(mine: list[Path], theirs: list[Path], mine_dir: Path, their_dir: Path) -> str:
    """Which frame numbers (OpenPose's ``..._<number>_keypoints.json``) one view lacks, for
    the error message; empty if the names carry no frame numbers."""

    def numbers(files: list[Path]) -> set[int] | None:
        found = [_OPENPOSE_FRAME.search(f.name) for f in files]
        return None if not all(found) else {int(m.group(1)) for m in found}

    a, b = numbers(mine), numbers(theirs)
    if a is None or b is None:
        return ""
    parts = []
    for folder, lacking in ((mine_dir, sorted(b - a)), (their_dir, sorted(a - b))):
        if lacking:
            shown = ", ".join(map(str, lacking[:5])) + (", ..." if len(lacking) > 5 else "")
            parts.append(f"{folder.name!r} lacks frame number(s) {shown}")
    return f" ({'; '.join(parts)})" if parts else ""


def read_openpose_folder(folder: str | os.PathLike) -> DetectionSequence:
    """OpenPose ``--write_json`` output of several cameras (see the module docstring).

    ``folder`` holds one sub-folder per camera; views are the sub-folder names, sorted
    (folders starting with ``.`` are skipped); frame ``f`` is each view's ``f``-th
    ``*_keypoints.json`` by name, and its index is ``f``. Skeleton ``body25``.
    """
    folder = Path(folder)
    view_dirs = sorted(d for d in folder.iterdir() if d.is_dir() and not d.name.startswith("."))
    if not view_dirs:
        raise ReaderError(
            f"{folder}: no camera sub-folders; expected one folder per camera holding OpenPose's "
            f"{_OPENPOSE_GLOB} files"
        )
    files = {d: sorted(d.glob(_OPENPOSE_GLOB)) for d in view_dirs}
    first = view_dirs[0]
    for d in view_dirs:
        if not files[d]:
            raise ReaderError(f"{d}: no {_OPENPOSE_GLOB} files (OpenPose --write_json output)")
        if len(files[d]) != len(files[first]):
            raise ReaderError(
                f"{d}: {len(files[d])} {_OPENPOSE_GLOB} files, but {first} has "
                f"{len(files[first])}; every view needs one file per frame"
                + _missing_frames(files[d], files[first], d, first)
            )
    per_view = [[_parse_openpose_file(p) for p in files[d]] for d in view_dirs]
    frames = [list(views) for views in zip(*per_view, strict=True)]
    return DetectionSequence(
        "body25", [d.name for d in view_dirs], frames, list(range(len(frames))), str(folder)
    )


def read_detections(path: str | os.PathLike) -> DetectionSequence:
    """A sequence of 2D detections: the mvgnn detections JSON (a file) or OpenPose
    ``--write_json`` output (a folder of per-camera folders); see the module docstring.

    Raises :class:`ReaderError` naming the file, the position in it and what was expected.
    """
    path = Path(path)
    if path.is_dir():
        return read_openpose_folder(path)
    return _read_mvgnn_json(path)


# --- writing ----------------------------------------------------------------------------------
def write_detections(path: str | os.PathLike, sequence: DetectionSequence) -> Path:
    """Write ``sequence`` as the mvgnn detections JSON; :func:`read_detections` reads it
    back exactly (float64 values are written as their shortest round-tripping decimals).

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
        ' "frames": [',
    ]
    for f, (index, frame) in enumerate(zip(sequence.indices, sequence.frames, strict=True)):
        entry = {_INDEX_KEY: index} | {
            view: people.tolist() for view, people in zip(sequence.views, frame, strict=True)
        }
        comma = "," if f + 1 < len(sequence.frames) else ""
        lines.append("  " + json.dumps(entry, allow_nan=False) + comma)
    lines.append("]}")
    return write_text_atomically(path, "\n".join(lines) + "\n")
