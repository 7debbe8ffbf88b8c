"""The stream every 2D-detections format gives: :class:`DetectionStream` of
:class:`DetectionFrame`, what a loader gives (:class:`ViewData`), the fault of one view
(:class:`FrameProblem`) and the joint sets and score bounds a file may use.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mvgnn.data.readers._detection_stream.files import format_numbers
from mvgnn.data.readers.errors import ReaderError
from mvgnn.skeletons import get_skeleton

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
