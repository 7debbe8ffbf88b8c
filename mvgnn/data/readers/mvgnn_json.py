"""The mvgnn detections JSON (the format: see :mod:`mvgnn.data.readers.detections`): parsing
it into a :class:`~mvgnn.data.readers._detection_stream.DetectionStream`, its structure checked
up front and each view's faults kept as problems of its frame, and writing a
:class:`~mvgnn.data.readers.detection_sequence.DetectionSequence` as one
(:func:`write_detections`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from mvgnn.data.readers._common import write_text_atomically
from mvgnn.data.readers._detection_stream import (
    DETECTION_SKELETONS,
    DetectionStream,
    FrameProblem,
    check_frame_number,
    checked_joints,
    is_number,
    numeric,
    preparsed,
    select_views,
    short,
    stack_people,
)
from mvgnn.data.readers.detection_sequence import DetectionSequence, _num_joints
from mvgnn.data.readers.errors import ReaderError
from mvgnn.data.readers.mmpose_json import is_mmpose_image, is_mmpose_video
from mvgnn.skeletons import get_skeleton

__all__ = ["write_detections"]

_INDEX_KEY = "index"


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
