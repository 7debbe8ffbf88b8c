"""What every 2D-detections format shares: the frame-by-frame stream and its checks.

:class:`DetectionStream` is what :func:`mvgnn.data.readers.open_detections` returns for every
format: an index of (camera, frame number) -> where that view's people are, built up front,
and a loader that reads one entry when its frame is reached. People are ``[P, J, 3]`` float64
rows (x px, y px, score): pixels in that camera's image (x right, y down), score in [0, 1]
with 0 = "not detected".

A fault of one file (or of one view of one frame) is a :class:`FrameProblem`: the stream
drops that view for that frame and records the message; any other :class:`ReaderError`
(a fault of the whole input) stops it.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mvgnn.data.readers._common import refuse_special_file
from mvgnn.data.readers.errors import ReaderError
from mvgnn.skeletons import get_skeleton

__all__ = [
    "DETECTION_SKELETONS",
    "MAX_CLAMPED_SCORE",
    "TOOL_MAX_SCORE",
    "DetectionFrame",
    "DetectionStream",
    "FrameProblem",
    "SkeletonChoice",
    "ViewData",
]

#: The joint sets a detections file may use (see :mod:`mvgnn.skeletons`).
DETECTION_SKELETONS = (
    "coco17",
    "coco18",
    "body25",
    "halpe26",
    "coco_wholebody133",
    "canonical15",
)
#: Scores in (1, MAX_CLAMPED_SCORE] are read as 1 (OpenPose's exceed 1 slightly).
MAX_CLAMPED_SCORE = 1.05
#: The same for the output of 2D tools: MMPose's SimCC heads (RTMPose, RTMW, and Pose2Sim /
#: RTMLib that run them) give unnormalised scores that reach about 1.1-1.3 (mmpose issues
#: 2755, 2939, 3122); a value past this is no score (a percentage, a pixel).
TOOL_MAX_SCORE = 2.0
#: How many files of each camera are opened up front to tell the skeleton (before the first
#: frame is read); more only if none of them holds a person.
SNIFF_FILES = 10
#: The largest frame number (int64's): a file may number its frames from 0 to this.
MAX_FRAME_NUMBER = 2**63 - 1
_DIGITS = re.compile(r"\d+")
_SPLIT_DIGITS = re.compile(r"(\d+)")
_SHOWN_NUMBERS = 8


class FrameProblem(ReaderError):
    """One file, or one view of one frame, that cannot be read; the stream drops that view
    for that frame, records the message in :attr:`DetectionFrame.problems` and goes on."""


@dataclass(frozen=True, eq=False)
class DetectionFrame:
    """One time step of a :class:`DetectionStream`.

    Attributes:
        number: the frame's number in the user's sequence (from the file names, MMPose's
            ``frame_id`` or the mvgnn JSON's ``index``).
        people: camera name -> ``[P, J, 3]`` float64 (x px, y px, score in [0, 1]). A camera
            with no data for this frame (no file, or a file that could not be read) is
            absent; one whose file holds no one maps to an empty ``[0, J, 3]``.
        problems: one line per view dropped from this frame, naming the file and the field.
        candidates: camera name -> per joint ``[n_j, 3]`` all the detector's candidates
            before it assembled people (OpenPose ``--part_candidates``), for the views whose
            files hold them.
    """

    number: int
    people: dict[str, np.ndarray]
    problems: tuple[str, ...] = ()
    candidates: dict[str, tuple[np.ndarray, ...]] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class ViewData:
    """What a loader gives for one view of one frame when it has more than the people:
    ``people [P, J, 3]`` and ``candidates``, per joint ``[n_j, 3]`` every candidate the
    detector found before assembling people (OpenPose's ``--part_candidates``)."""

    people: np.ndarray
    candidates: tuple[np.ndarray, ...]


class DetectionStream:
    """2D detections of several cameras, read frame by frame as they are iterated.

    Attributes:
        skeleton: the joint set of every person, one of :data:`DETECTION_SKELETONS`.
        views: the camera names, in order.
        source: the path read (named in messages).
        numbers: the frame numbers, ascending: the union over the cameras.
        fps: frames per second where the format gives it, else ``None``.
        strict: whether a fault of one file raises (:class:`ReaderError`) when its frame is
            read, instead of dropping that view with a problem (default).

    ``len(stream)`` is the number of frames; iterating yields one :class:`DetectionFrame`
    per number (each time anew, reading the files again); :meth:`frame` reads one.
    :meth:`report` describes the gaps of each camera.

    Built by the format readers from ``index[view][number]`` (an entry: a path, or data read
    up front) and ``load(entry) -> [P, J, 3]``, which raises :class:`FrameProblem` for an
    entry that cannot be read. ``entry_word`` names an entry in :meth:`report` ("file").
    """

    def __init__(
        self,
        skeleton: str,
        views: Sequence[str],
        index: Mapping[str, Mapping[int, Any]],
        load: Callable[[Any], np.ndarray],
        *,
        source: str | os.PathLike,
        fps: float | None = None,
        entry_word: str = "file",
        strict: bool = False,
    ) -> None:
        self.skeleton = skeleton
        self.views = list(views)
        self.source = str(source)
        self.fps = fps
        self._index = {view: dict(index[view]) for view in self.views}
        self._load = load
        self._entry_word = entry_word
        self.strict = bool(strict)
        self.numbers = sorted(set().union(*self._index.values()))
        self._number_set = set(self.numbers)
        self._failed: dict[str, set[int]] = {view: set() for view in self.views}

    @property
    def num_joints(self) -> int:
        return get_skeleton(self.skeleton).num_joints

    def __len__(self) -> int:
        return len(self.numbers)

    def __iter__(self) -> Iterator[DetectionFrame]:
        for number in self.numbers:
            yield self.frame(number)

    def __repr__(self) -> str:
        return (
            f"DetectionStream({self.source!r}, skeleton={self.skeleton!r}, views={self.views}, "
            f"{len(self)} frames)"
        )

    def frame(self, number: int) -> DetectionFrame:
        """Frame ``number`` (one of :attr:`numbers`), read now; ``KeyError`` for another."""
        if number not in self._number_set:
            raise KeyError(f"{self.source}: no frame number {number}")
        people, problems, candidates = {}, [], {}
        for view in self.views:
            entries = self._index[view]
            if number not in entries:
                continue
            try:
                loaded = self._load(entries[number])
            except FrameProblem as err:
                if self.strict:
                    raise ReaderError(str(err)) from None
                problems.append(str(err))
                self._failed[view].add(number)
                continue
            if isinstance(loaded, ViewData):
                people[view], candidates[view] = loaded.people, loaded.candidates
            else:
                people[view] = loaded
        return DetectionFrame(int(number), people, tuple(problems), candidates)

    def report(self) -> list[str]:
        """One line per camera: the frames it has, those it lacks and, once iterated, those
        whose entry could not be read."""
        everything = set(self.numbers)
        lines = []
        for view in self.views:
            mine = set(self._index[view])
            others = set().union(*(set(self._index[o]) for o in self.views if o != view))
            line = f"camera {view!r}: " + self._coverage(mine, others, everything)
            if self._failed[view]:
                failed = self._failed[view]
                line += f"; frame(s) {format_numbers(failed)} could not be read (see the problems)"
            lines.append(line)
        return lines

    def _coverage(self, mine: set[int], others: set[int], everything: set[int]) -> str:
        if others and not mine & others:
            return (
                f"frames {format_numbers(mine)}, the others {format_numbers(others)}: no frame "
                "in common"
            )
        missing = everything - mine
        if missing:
            return (
                f"no {self._entry_word} for frames {format_numbers(missing)} ({len(missing)} of "
                f"{len(everything)})"
            )
        return f"all {len(everything)} frames ({format_numbers(mine)})"


# --- numbers and names ------------------------------------------------------------------------
def format_numbers(numbers) -> str:
    """``[0, 1, 2, 5, 7, 8]`` -> ``"0-2, 5, 7, 8"``; runs of 3 or more as ranges, the first
    few pieces only."""
    numbers = sorted(numbers)
    pieces: list[str] = []
    start = 0
    for i in range(1, len(numbers) + 1):
        if i < len(numbers) and numbers[i] == numbers[i - 1] + 1:
            continue
        run = numbers[start:i]
        pieces += [f"{run[0]}-{run[-1]}"] if len(run) >= 3 else [str(n) for n in run]
        start = i
    if len(pieces) > _SHOWN_NUMBERS:
        pieces = [*pieces[:_SHOWN_NUMBERS], "..."]
    return ", ".join(pieces)


def natural_key(name: str) -> tuple:
    """Sort key ordering the digit runs of a name as integers (``x9`` before ``x10``)."""
    return tuple(
        (0, int(piece)) if piece.isdecimal() else (1, piece) for piece in _SPLIT_DIGITS.split(name)
    )


def sub_folders(folder: Path) -> list[Path]:
    """The non-hidden sub-folders of ``folder``, in natural order."""
    try:
        entries = list(os.scandir(folder))
    except OSError as err:
        raise ReaderError(f"{folder}: cannot be read ({err.strerror})") from None
    found = [Path(e.path) for e in entries if e.is_dir() and not e.name.startswith(".")]
    return sorted(found, key=lambda p: natural_key(p.name))


def _special_mode(entry: os.DirEntry) -> int | None:
    """The ``st_mode`` of an entry that is neither a regular file nor a folder (a FIFO, a
    device, a socket; a link followed), ``None`` for others and for a broken link."""
    if entry.is_file() or entry.is_dir():
        return None
    try:
        return entry.stat().st_mode
    except OSError:
        return None


def files_ending(folder: Path, suffix: str, kind: str = "frame") -> list[Path]:
    """The non-hidden files of ``folder`` whose name ends with ``suffix``; such a name on a
    FIFO, a device or a socket raises :class:`ReaderError` naming it (it is never opened: a
    FIFO would wait for a writer forever), as a file of ``kind`` (of
    :data:`~mvgnn.data.readers._common.FILE_LIMITS`)."""
    try:
        entries = list(os.scandir(folder))
    except OSError as err:
        raise ReaderError(f"{folder}: cannot be read ({err.strerror})") from None
    found = []
    for e in entries:
        if not e.name.endswith(suffix) or e.name.startswith("."):
            continue
        if e.is_file():
            found.append(Path(e.path))
        elif (mode := _special_mode(e)) is not None:
            refuse_special_file(e.path, mode, kind)
    return found


def has_file_ending(folder: Path, suffix: str) -> bool:
    """Whether ``folder`` holds a non-hidden file ending with ``suffix`` (stops at the first;
    a FIFO, device or socket of such a name counts, for :func:`files_ending` to refuse)."""
    try:
        with os.scandir(folder) as entries:
            return any(
                e.name.endswith(suffix)
                and not e.name.startswith(".")
                and (e.is_file() or _special_mode(e) is not None)
                for e in entries
            )
    except OSError:
        return False


def number_files(folder: Path, files: Sequence[Path], suffix: str) -> dict[int, Path]:
    """Frame number -> file, ascending: the last run of digits of each name before
    ``suffix``, as an integer; files without digits take their position in a natural sort.

    Raises :class:`ReaderError` naming the files when two hold the same number or when some
    are numbered and some are not.
    """
    numbered: dict[int, Path] = {}
    plain: list[Path] = []
    for path in sorted(files, key=lambda p: (natural_key(p.name), p.name)):
        digits = _DIGITS.findall(path.name[: len(path.name) - len(suffix)])
        if not digits:
            plain.append(path)
            continue
        number = int(digits[-1])
        if number > MAX_FRAME_NUMBER:
            raise ReaderError(
                f"{path}: frame number {digits[-1]} (the last digits of the name) is over "
                f"{MAX_FRAME_NUMBER}, the largest frame number"
            )
        if number in numbered:
            raise ReaderError(
                f"{folder}: {numbered[number].name} and {path.name} both hold frame number "
                f"{number}, expected one file per frame"
            )
        numbered[number] = path
    if numbered and plain:
        some = next(iter(numbered.values()))
        raise ReaderError(
            f"{folder}: {plain[0].name} has no frame number in its name but {some.name} has; "
            "expected every file of a camera numbered (or none)"
        )
    if plain:
        return dict(enumerate(plain))
    return dict(sorted(numbered.items()))


def check_frame_number(number: int, where: str) -> None:
    """Raise :class:`ReaderError` (``where``: the file and the field) unless ``number`` is a
    frame number: an integer from 0 to :data:`MAX_FRAME_NUMBER`."""
    if not 0 <= number <= MAX_FRAME_NUMBER:
        raise ReaderError(
            f"{where}: {number}, expected a frame number from 0 to {MAX_FRAME_NUMBER}"
        )


def select_views(available: Sequence[str], views: Sequence[str] | None, source) -> list[str]:
    """``views`` (in that order) if given, each one of ``available``, else ``available``."""
    if views is None:
        return list(available)
    if isinstance(views, str):
        raise ValueError(f"views={views!r}: expected a list of camera names, not one name")
    views = [str(v) for v in views]
    if not views:
        raise ValueError("views=[]: expected at least one camera name")
    if len(set(views)) != len(views):
        raise ValueError(f"views={views}: the names repeat, expected unique camera names")
    lacking = [v for v in views if v not in available]
    if lacking:
        raise ReaderError(
            f"{source}: no camera {lacking[0]!r} in the detections; their cameras are "
            f"{list(available)}"
        )
    return views


# --- skeletons --------------------------------------------------------------------------------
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
    return DetectionStream(choice.name, names, index, lambda path: read(path, choice),
                           source=folder)  # fmt: skip
