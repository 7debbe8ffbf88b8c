"""Reading a format's values into the stream: the skeleton of a folder's files
(:func:`sniff_skeleton`), the checks of a person's joints and scores, and the stream of a
folder of per-frame files (:func:`camera_files_stream`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mvgnn.data.readers._detection_stream.files import (
    files_ending,
    number_files,
    select_views,
    sub_folders,
)
from mvgnn.data.readers._detection_stream.stream import (
    DETECTION_SKELETONS,
    DetectionStream,
    FrameProblem,
)
from mvgnn.data.readers.errors import ReaderError

#: How many files of each camera are opened up front to tell the skeleton (before the first
#: frame is read); more only if none of them holds a person.
SNIFF_FILES = 10


def check_skeleton_argument(skeleton: str | None) -> None:
    if skeleton is not None and skeleton not in DETECTION_SKELETONS:
        raise ValueError(f"skeleton={skeleton!r}: expected one of {', '.join(DETECTION_SKELETONS)}")


def check_max_score(max_score: float) -> float:
    max_score = float(max_score)
    if not (np.isfinite(max_score) and max_score >= 1.0):
        raise ValueError(f"max_score={max_score}: expected a finite number of at least 1")
    return max_score


@dataclass(frozen=True)
class SkeletonChoice:
    """The skeleton of a folder of files: ``name``, whether the caller gave it, and else the
    file and count it was told from (``first``, ``first_count``)."""

    name: str
    given: bool
    first: str = ""
    first_count: int = 0

    def wrong_count(
        self, where: str, count: int, table: Mapping[int, str], expected: int, unit: str
    ) -> ReaderError:
        """The error of a person with ``count`` ``unit`` (values / rows) where the skeleton
        needs ``expected``: another skeleton's count when this one was detected -> a
        :class:`ReaderError` (mixed skeletons); otherwise a :class:`FrameProblem`."""
        other = table.get(count)
        if other is not None and other != self.name and not self.given:
            return ReaderError(
                f"{where} has {count} {unit} ({other}), but {self.first} has "
                f"{self.first_count} ({self.name}); expected one skeleton in every file (name "
                "one with skeleton= to read only its files)"
            )
        return FrameProblem(f"{where} has {count} {unit}, expected {expected} ({self.name})")


def sniff_skeleton(
    files: Mapping[str, Sequence[Path]],
    count_of: Callable[[Path], int | None],
    table: Mapping[int, str],
    unit: str,
    source,
) -> SkeletonChoice:
    """The skeleton told from the first person found: each camera's first
    :data:`SNIFF_FILES` files are opened (all files only if none of them holds a person).

    ``count_of(path)`` is the count of a file's first person (``None``: no one, unreadable);
    counts not in ``table`` are passed over. Two cameras whose counts differ raise a
    :class:`ReaderError` naming both files.
    """
    found: list[tuple[Path, int]] = []
    unknown: list[tuple[Path, int]] = []
    for view_files in files.values():
        hit = _first_known(view_files[:SNIFF_FILES], count_of, table, unknown)
        if hit is not None:
            found.append(hit)
    if not found:
        for view_files in files.values():
            hit = _first_known(view_files[SNIFF_FILES:], count_of, table, unknown)
            if hit is not None:
                found.append(hit)
                break
    if not found and unknown:
        path, count = unknown[0]
        known = ", ".join(f"{n} {name}" for n, name in sorted(table.items()))
        raise ReaderError(
            f"{path}: people of {count} {unit}, which is no skeleton known here ({known}); "
            "convert them to one of these"
        )
    if not found:
        raise ReaderError(
            f"{source}: no file holds a person, so the skeleton cannot be told; name it with "
            f"skeleton= (one of {', '.join(DETECTION_SKELETONS)})"
        )
    (first, count), *rest = found
    for path, other in rest:
        if other != count:
            raise ReaderError(
                f"{path}: {other} {unit} a person ({table[other]}), but {first}: {count} "
                f"({table[count]}); expected one skeleton in every camera (name one with "
                "skeleton= to read only its files)"
            )
    return SkeletonChoice(table[count], False, str(first), count)


def _first_known(files, count_of, table, unknown: list) -> tuple[Path, int] | None:
    """The first file whose first person has a count of ``table``; files of other counts
    are appended to ``unknown``."""
    for path in files:
        count = count_of(path)
        if count in table:
            return path, count
        if count is not None:
            unknown.append((path, count))
    return None


# --- values -----------------------------------------------------------------------------------
def is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def short(value) -> str:
    """``value`` as (at most 60 characters of) JSON, for messages."""
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def numeric(value) -> np.ndarray | None:
    """``value`` as a float64 array if it is a rectangular nest of numbers, else ``None``."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if array.dtype.kind not in "iuf":
        return None
    return array.astype(np.float64)


def checked_joints(joints: np.ndarray, where: Callable[[int], str], max_score: float):
    """``joints [J, 3]`` (x px, y px, score) checked for finite values and scores in
    [0, ``max_score``], scores above 1 clamped to 1; ``where(j)`` names joint ``j``.

    Raises :class:`FrameProblem`.
    """
    bad = ~np.isfinite(joints).all(axis=1)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise FrameProblem(f"{where(j)}: a NaN or infinite value, expected finite numbers")
    scores = joints[:, 2]
    bad = (scores < 0) | (scores > max_score)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        hint = "; pass max_score to read higher scores as 1" if scores[j] > 0 else ""
        raise FrameProblem(
            f"{where(j)}: score {scores[j]:g}, expected in [0, 1] (0 = not detected; up to "
            f"{max_score:g} is read as 1{hint})"
        )
    joints[:, 2] = np.minimum(scores, 1.0)
    return joints


def preparsed(entry) -> np.ndarray:
    """The loader of entries read up front: a copy of the people, or the
    :class:`FrameProblem` of the message kept in their place."""
    if isinstance(entry, str):
        raise FrameProblem(entry)
    return entry.copy()


def stack_people(people: list[np.ndarray], num_joints: int) -> np.ndarray:
    """``[P, J, 3]`` of ``P`` arrays ``[J, 3]`` (``[0, J, 3]`` for none)."""
    return np.stack(people) if people else np.zeros((0, num_joints, 3))


def camera_files_stream(
    folder: Path,
    views: Sequence[str] | None,
    suffix: str,
    no_files: str,
    skeleton: str | None,
    count_of: Callable[[Path], int | None],
    table: Mapping[int, str],
    unit: str,
    read: Callable[[Path, SkeletonChoice], Any],
) -> DetectionStream:
    """The stream of a folder of camera sub-folders, one ``*<suffix>`` file per frame
    (OpenPose's ``--write_json``, MMPose's per-image predictions): the files numbered by
    :func:`number_files`, the skeleton ``skeleton`` or told by :func:`sniff_skeleton`
    (``count_of``, ``table``, ``unit``), each file read by ``read(path, choice)`` when its
    frame is reached. ``no_files``: what a camera folder without such files is told to hold.
    """
    cameras = {d.name: d for d in sub_folders(folder)}
    names = select_views(list(cameras), views, folder)
    index = {}
    for name in names:
        files = files_ending(cameras[name], suffix)
        if not files:
            raise ReaderError(f"{cameras[name]}: no *{suffix} files; {no_files}")
        index[name] = number_files(cameras[name], files, suffix)
    if skeleton is not None:
        choice = SkeletonChoice(skeleton, True)
    else:
        ordered = {name: list(index[name].values()) for name in names}
        choice = sniff_skeleton(ordered, count_of, table, unit, folder)
    return DetectionStream(
        choice.name, names, index, lambda path: read(path, choice), source=folder
    )
