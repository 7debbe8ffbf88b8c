"""A whole sequence of 2D detections in memory: :class:`DetectionSequence` (what
:func:`~mvgnn.data.readers.detections.read_detections` gives and
:func:`~mvgnn.data.readers.detections.write_detections` writes), its shapes and values checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mvgnn.data.readers._detection_stream import DETECTION_SKELETONS, is_number
from mvgnn.skeletons import get_skeleton

__all__ = ["DetectionSequence"]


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
