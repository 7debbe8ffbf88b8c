"""MMPose prediction JSON: what ``MMPoseInferencer(...)(inputs, pred_out_dir=...)`` writes.

Two layouts of one folder:

* **videos**: one JSON per camera, named as the rig's camera (``cam0.json``: camera
  ``cam0``), as the inferencer writes it for a video input: a list of frames ::

      [{"frame_id": 0,
        "instances": [{"keypoints": [[x, y], ...], "keypoint_scores": [s, ...],
                       "bbox": [[x1, y1, x2, y2]], "bbox_score": b}, ...]},
       ...]

  The frame number is ``frame_id``. Each camera's file is read whole when the folder is
  opened (the format holds all its frames in one file); only the people are kept.
* **images**: one sub-folder per camera, holding one JSON per image, as the inferencer
  writes it for image inputs: a list of instances (as above). The frame number is the last
  run of digits of the file name (``cam0_000042.json`` -> 42), as an integer; with no digits
  in any name of a camera, its position in the natural order of the names. Each file is
  read when its frame is reached.

The files of MMPose's demo scripts (``{"meta_info": ..., "instance_info": [...]}``) are read
too. Skeleton: from the number of keypoints a person (:data:`MMPOSE_JOINTS`: 17 coco17, 26
halpe26, 133 coco_wholebody133), or named by ``skeleton=``. Values: pixels (x right, y down);
scores in [0, 1], up to ``max_score`` read as 1 (MMPose's SimCC heads, RTMPose / RTMW, give
scores a little above 1).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mvgnn.data.readers import _common
from mvgnn.data.readers._detection_stream import (
    DETECTION_SKELETONS,
    TOOL_MAX_SCORE,
    DetectionStream,
    FrameProblem,
    SkeletonChoice,
    camera_files_stream,
    check_frame_number,
    check_max_score,
    check_skeleton_argument,
    checked_joints,
    files_ending,
    has_file_ending,
    natural_key,
    numeric,
    preparsed,
    select_views,
    short,
    stack_people,
    sub_folders,
)
from mvgnn.data.readers.errors import ReaderError
from mvgnn.skeletons import get_skeleton

__all__ = [
    "MMPOSE_JOINTS",
    "is_mmpose_image",
    "is_mmpose_video",
    "mmpose_layout",
    "open_mmpose_folder",
]

_SUFFIX = ".json"
#: Keypoints a person -> the skeleton.
MMPOSE_JOINTS = {
    get_skeleton(name).num_joints: name for name in ("coco17", "halpe26", "coco_wholebody133")
}
_VIDEO = 'a list of frames {"frame_id", "instances"}'


def load_json(path: Path):
    """One image's predictions, parsed (within the limit of a per-frame file)."""
    return _common.load_json(path, "frame")


def _unwrapped(data):
    """The predictions of a file: the demo scripts' ``instance_info`` or the file itself."""
    if isinstance(data, Mapping) and "instance_info" in data:
        return data["instance_info"]
    return data


def is_mmpose_video(data) -> bool:
    """Whether parsed JSON ``data`` is one video's predictions (a list of frame_id /
    instances)."""
    data = _unwrapped(data)
    return (
        isinstance(data, list)
        and bool(data)
        and isinstance(data[0], Mapping)
        and "frame_id" in data[0]
        and "instances" in data[0]
    )


def is_mmpose_image(data) -> bool:
    """Whether parsed JSON ``data`` is one image's predictions (a list of instances)."""
    data = _unwrapped(data)
    return isinstance(data, list) and not is_mmpose_video(data) and _first_count(data) is not None


def mmpose_layout(folder: str | os.PathLike) -> str | None:
    """``"videos"`` when ``folder`` holds JSON files, ``"images"`` when its sub-folders do,
    else ``None`` (the files are not opened)."""
    folder = Path(folder)
    if has_file_ending(folder, _SUFFIX):
        return "videos"
    if any(has_file_ending(d, _SUFFIX) for d in sub_folders(folder)):
        return "images"
    return None


def open_mmpose_folder(
    folder: str | os.PathLike,
    *,
    skeleton: str | None = None,
    views: Sequence[str] | None = None,
    max_score: float = TOOL_MAX_SCORE,
) -> DetectionStream:
    """The :class:`DetectionStream` of a folder of MMPose predictions, either layout (see
    the module docstring). Cameras in natural order of their names (``views=`` picks and
    orders them).

    Raises :class:`ReaderError` for a folder of neither layout, a video file that is not a
    list of frames or repeats a ``frame_id``, names that repeat a frame number, and
    cameras of different skeletons.
    """
    check_skeleton_argument(skeleton)
    max_score = check_max_score(max_score)
    folder = Path(folder)
    layout = mmpose_layout(folder)
    if layout == "videos":
        return _open_videos(folder, skeleton, views, max_score)
    if layout == "images":
        return _open_images(folder, skeleton, views, max_score)
    raise ReaderError(
        f"{folder}: no JSON files; expected MMPose predictions: one JSON per camera (of a "
        "video) or one sub-folder per camera of per-image JSON files"
    )


# --- instances --------------------------------------------------------------------------------
def parse_instances(instances, prefix: str, choice: SkeletonChoice, max_score: float) -> np.ndarray:
    """A list of MMPose instances -> ``[P, J, 3]`` float64 (x px, y px, score); ``prefix``
    names the list in messages (``f"{prefix}[{i}]"``). Raises :class:`FrameProblem` (or
    :class:`ReaderError` for another skeleton than the one detected)."""
    skel = get_skeleton(choice.name)
    if not isinstance(instances, list):
        raise FrameProblem(f"{prefix}: expected a list of instances, got {short(instances)}")
    people = []
    for i, instance in enumerate(instances):
        where = f"{prefix}[{i}]"
        if not isinstance(instance, Mapping):
            raise FrameProblem(
                f"{where}: expected an object with 'keypoints' and 'keypoint_scores', got "
                f"{short(instance)}"
            )
        for key in ("keypoints", "keypoint_scores"):
            if key not in instance:
                raise FrameProblem(f"{where}: missing key {key!r}")
        xy = numeric(instance["keypoints"])
        if xy is None or xy.ndim != 2 or xy.shape[1] != 2:
            got = f"rows of {xy.shape[-1]} numbers" if xy is not None and xy.ndim == 2 else None
            raise FrameProblem(
                f"{where}: 'keypoints': expected a list of [x, y] pairs, got "
                f"{got or short(instance['keypoints'])}"
            )
        if xy.shape[0] != skel.num_joints:
            raise choice.wrong_count(
                f"{where}: 'keypoints'", xy.shape[0], MMPOSE_JOINTS, skel.num_joints, "rows"
            )
        scores = numeric(instance["keypoint_scores"])
        if scores is None or scores.shape != (skel.num_joints,):
            raise FrameProblem(
                f"{where}: 'keypoint_scores': expected {skel.num_joints} numbers, got "
                f"{short(instance['keypoint_scores'])}"
            )
        people.append(
            checked_joints(
                np.column_stack([xy, scores]),
                lambda j, where=where: f"{where}: joint {j} ({skel.joints[j]})",
                max_score,
            )
        )
    return stack_people(people, skel.num_joints)


def _first_count(instances) -> int | None:
    """The number of keypoints of the first instance whose ``keypoints`` is a list."""
    for instance in instances if isinstance(instances, list) else ():
        keypoints = instance.get("keypoints") if isinstance(instance, Mapping) else None
        if isinstance(keypoints, list) and keypoints:
            return len(keypoints)
    return None


# --- videos -----------------------------------------------------------------------------------
def _open_videos(folder: Path, skeleton, views, max_score: float) -> DetectionStream:
    files = sorted(files_ending(folder, _SUFFIX, "detections"), key=lambda p: natural_key(p.name))
    cameras = {p.name[: -len(_SUFFIX)]: p for p in files}
    names = select_views(list(cameras), views, folder)
    choice = SkeletonChoice(skeleton, True) if skeleton is not None else None
    index: dict[str, dict[int, Any]] = {}
    pending: dict[str, dict[int, Any]] = {}  # cameras read before any person was seen
    # One camera's file at a time: only its people are kept.
    for name in names:
        frames = _video_frames(cameras[name])
        if choice is None:
            choice = _video_skeleton(cameras[name], frames)
        if choice is None:
            pending[name] = frames
            continue
        index[name] = _parsed_frames(cameras[name], frames, choice, max_score)
    if choice is None:
        raise ReaderError(
            f"{folder}: no prediction holds a person, so the skeleton cannot be told; name it "
            f"with skeleton= (one of {', '.join(DETECTION_SKELETONS)})"
        )
    for name, frames in pending.items():
        index[name] = _parsed_frames(cameras[name], frames, choice, max_score)
    return DetectionStream(
        choice.name, names, index, preparsed, source=folder, entry_word="prediction"
    )


def _video_frames(path: Path) -> dict[int, Any]:
    """``frame_id`` -> the raw instances of one video's predictions, checked for the
    layout (a :class:`ReaderError` for a file that is not one video's predictions)."""
    data = _common.load_json(path, "detections")
    frames = _unwrapped(data)
    if not isinstance(frames, list) or not frames:
        if isinstance(data, Mapping) and "skeleton" in data and "frames" in data:
            raise ReaderError(
                f"{path}: this is an mvgnn detections JSON, not MMPose predictions; pass the "
                "file itself"
            )
        raise ReaderError(f"{path}: expected MMPose predictions of a video: {_VIDEO}")
    if is_mmpose_image(frames):
        raise ReaderError(
            f"{path}: holds one image's MMPose predictions (a list of instances), expected "
            f"one video's ({_VIDEO}); for images give each camera a sub-folder of per-image "
            "JSON files"
        )
    out: dict[int, Any] = {}
    for k, entry in enumerate(frames):
        where = f"{path}: [{k}]"
        if not isinstance(entry, Mapping) or "frame_id" not in entry or "instances" not in entry:
            raise ReaderError(f"{where}: expected an object {{'frame_id', 'instances'}}")
        number = entry["frame_id"]
        if not isinstance(number, int) or isinstance(number, bool):
            raise ReaderError(f"{where}['frame_id']: expected an integer, got {short(number)}")
        check_frame_number(number, f"{where}['frame_id']")
        if number in out:
            raise ReaderError(f"{where}['frame_id']: {number} repeats, expected unique frame ids")
        out[number] = entry["instances"]
    return out


def _video_skeleton(path: Path, frames: Mapping[int, Any]) -> SkeletonChoice | None:
    """The skeleton of the first person of a video's predictions with a known count."""
    for instances in frames.values():
        count = _first_count(instances)
        if count in MMPOSE_JOINTS:
            return SkeletonChoice(MMPOSE_JOINTS[count], False, str(path), count)
    return None


def _parsed_frames(path: Path, frames, choice: SkeletonChoice, max_score: float) -> dict:
    return {
        number: _parsed(instances, f"{path}: frame_id {number}: instances", choice, max_score)
        for number, instances in frames.items()
    }


def _parsed(instances, prefix: str, choice: SkeletonChoice, max_score: float):
    """The people of one frame, or the message of its :class:`FrameProblem`."""
    try:
        return parse_instances(instances, prefix, choice, max_score)
    except FrameProblem as err:
        return str(err)


# --- images -----------------------------------------------------------------------------------
def _open_images(folder: Path, skeleton, views, max_score: float) -> DetectionStream:
    return camera_files_stream(
        folder,
        views,
        _SUFFIX,
        "expected one MMPose prediction file per image",
        skeleton,
        _first_image_count,
        MMPOSE_JOINTS,
        "keypoints",
        lambda path, choice: read_image_predictions(path, choice, max_score),
    )


def _first_image_count(path: Path) -> int | None:
    try:
        return _first_count(_unwrapped(load_json(path)))
    except ReaderError:
        return None


def read_image_predictions(
    path: Path, choice: SkeletonChoice, max_score: float = TOOL_MAX_SCORE
) -> np.ndarray:
    """One image's MMPose predictions -> ``[P, J, 3]`` float64 (x px, y px, score).
    Raises :class:`FrameProblem` for a file that cannot be read as such."""
    try:
        data = _unwrapped(load_json(path))
    except ReaderError as err:
        raise FrameProblem(str(err)) from None
    if not isinstance(data, list):
        raise FrameProblem(
            f"{path}: expected one image's MMPose predictions (a list of instances), got "
            f"{short(data)}"
        )
    return parse_instances(data, f"{path}: instances", choice, max_score)
