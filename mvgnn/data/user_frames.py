"""A user's calibration and 2D detections as :class:`~mvgnn.data.frame.Frame` s, and back.

:func:`load_user_frames` is the data side of inference on a user's own recording: a rig
(:func:`~mvgnn.data.readers.read_rig`, any calibration format) and a
:class:`~mvgnn.data.readers.DetectionSequence` (:func:`~mvgnn.data.readers.read_detections`:
the mvgnn detections JSON or OpenPose folders) become one frame per time step, with no ground
truth. :func:`frames_to_detections` goes the other way for frames whose evidence is grouped
into 2D people (e.g. synthetic scenes), so a scene can be exported as an example user file.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import torch

from mvgnn.data.frame import Frame
from mvgnn.data.readers import (
    DETECTION_SKELETONS,
    DetectionSequence,
    DetectionStream,
    ReaderError,
    open_detections,
    read_rig_or_shipped,
)
from mvgnn.data.real_evidence import evidence_from_people
from mvgnn.geometry import Rig, RigWarning, check_rig
from mvgnn.skeletons import get_skeleton

__all__ = ["UserFrames", "UserRig", "frames_to_detections", "load_user_frames"]

MIN_VIEWS = 2


def _space_vector(value, name: str, positive: bool) -> torch.Tensor:
    try:
        vector = torch.as_tensor(value, dtype=torch.float32).reshape(-1)
    except (TypeError, ValueError, RuntimeError):
        raise ValueError(f"load_user_frames: {name} is not 3 numbers (mm)") from None
    if vector.numel() != 3 or not torch.isfinite(vector).all():
        raise ValueError(f"load_user_frames: {name} = {value}, expected 3 finite numbers (mm)")
    if positive and not (vector > 0).all():
        raise ValueError(f"load_user_frames: {name} = {value}, expected 3 positive sizes (mm)")
    return vector


def _normalised(people: Mapping[str, np.ndarray]) -> int:
    """The count of detected joints if every one lies in [0, 1] x [0, 1] (coordinates
    normalised by the image size, as some tools and 4D-Association's files store them), else
    0: in pixels they would all land in the top-left pixel and make nonsense 3D poses
    without any other sign of trouble."""
    detected = 0
    for pose in people.values():
        seen = pose[..., 2] > 0
        if seen.any():
            if np.abs(pose[..., :2][seen]).max() > 1.0:
                return 0  # one joint beyond 1 px: pixels
            detected += int(seen.sum())
    return detected


class UserRig:
    """A user's calibrated cameras matched by name to the views of their detections, with the
    capture space: :meth:`frame` turns one frame of 2D people into a
    :class:`~mvgnn.data.frame.Frame`.

    Args:
        rig: the calibration (a :class:`~mvgnn.geometry.Rig`).
        views: the detections' camera names: a subset of the rig's cameras, in any order.
        skeleton: the detections' joint set
            (:data:`~mvgnn.data.readers.DETECTION_SKELETONS`).
        min_score: joints scoring below it are dropped (see
            :func:`~mvgnn.data.real_evidence.evidence_from_people`).
        space_center, space_size: the capture space ``[3]`` (mm, world); each defaults to
            :func:`~mvgnn.data.synthetic.capture_space_from_cameras` of the used cameras.
        source, rig_source: named in messages.
        dtype: float dtype of the cameras and pixel tables.

    Before any frame the rig is checked (:func:`~mvgnn.geometry.sanity.check_rig`): a rig
    whose scale says metres is converted to mm, with a warning; a camera of the rig that no
    view of the detections names, cameras that are identical, far from the others, absurdly
    distorted or blind to the capture space, and a capture space beyond human scale each get
    one :class:`~mvgnn.geometry.sanity.RigWarning` naming the camera or the key.

    Attributes:
        names: the used cameras, in the rig's order; ``cameras`` their
            :class:`~mvgnn.geometry.Camera` ``[V]``; ``space_center``, ``space_size``.
        dropped: the detected joints dropped so far for lying outside their image, and
            ``first_dropped`` a description of the first.

    Raises:
        ReaderError: a view that the rig lacks (naming the rig's cameras) or fewer than 2.
        ValueError: a bad ``min_score``, ``space_center`` or ``space_size`` (a
            :class:`~mvgnn.geometry.sanity.RigScaleError` for a box that cannot hold a
            person); a derived capture space whose search would exceed the memory budget.
    """

    def __init__(
        self,
        rig: Rig,
        views: Sequence[str],
        skeleton: str,
        *,
        min_score: float = 0.05,
        space_center=None,
        space_size=None,
        source: str = "detections",
        rig_source: str = "the rig",
        dtype: torch.dtype = torch.float32,
    ):
        if not 0.0 <= float(min_score) <= 1.0:  # NaN fails too
            raise ValueError(f"load_user_frames: min_score = {min_score}, expected in [0, 1]")
        unknown = [name for name in views if name not in rig.names]
        if unknown:
            raise ReaderError(
                f"{source}: view {unknown[0]!r} is not a camera of {rig_source}; its cameras "
                f"are {rig.names}"
            )
        used = [v for v, name in enumerate(rig.names) if name in views]
        if len(used) < MIN_VIEWS:
            raise ReaderError(
                f"{source}: {len(used)} view(s) {list(views)}, expected at least {MIN_VIEWS} "
                "cameras to triangulate from"
            )
        self.names = [rig.names[v] for v in used]
        missing = [name for name in rig.names if name not in views]
        if missing:
            warnings.warn(
                f"{source}: no detections for camera(s) {missing} of {rig_source} (the "
                f"detections' views are {list(views)}); those cameras are left out: name the "
                "views (folders, files) as the calibration's cameras to use them",
                RigWarning,
                stacklevel=3,
            )
        self.skeleton, self.min_score = skeleton, float(min_score)
        self.source, self.dtype = str(source), dtype
        if space_center is not None:
            space_center = _space_vector(space_center, "space_center", positive=False)
        if space_size is not None:
            space_size = _space_vector(space_size, "space_size", positive=True)

        def derive(cameras):
            from mvgnn.data.synthetic import capture_space_from_cameras

            try:
                return capture_space_from_cameras(cameras)
            except ValueError as err:
                raise ValueError(
                    f"load_user_frames: cannot infer the capture space of {rig_source} ({err}); "
                    "pass space_center and space_size (mm)"
                ) from None

        # Units (a rig in metres is converted), cameras, the capture box: before any frame.
        checked = check_rig(
            rig.cameras[torch.as_tensor(used)].to(dtype),
            self.names,
            source=rig_source,
            space_center=space_center,
            space_size=space_size,
            derive_space=derive,
            where="load_user_frames",
        )
        for message in checked.warnings:
            warnings.warn(message, RigWarning, stacklevel=3)
        self.cameras = checked.cameras
        self.space_center, self.space_size = checked.space_center, checked.space_size
        self._sizes = self.cameras.image_size.cpu().double().numpy()  # [V, 2] (width, height)
        self._joints = get_skeleton(skeleton).joints
        self.dropped, self.first_dropped = 0, None

    def frame(
        self,
        number: int,
        people: Mapping[str, np.ndarray],
        candidates: Mapping[str, Sequence[np.ndarray]] | None = None,
    ) -> Frame:
        """The frame of the 2D people ``people`` (camera name -> ``[P, J, 3]`` x px, y px,
        score) at ``number``: its views are the used cameras present in ``people``, in the
        rig's order (a camera without data that frame is left out, so the frame may have
        fewer than two views); joints outside their image are dropped (counted in
        :attr:`dropped`).

        ``candidates``: camera name -> per joint ``[n_j, 3]`` all the detector's candidates
        (:attr:`~mvgnn.data.readers.DetectionFrame.candidates`), for the views that have them.

        Raises ReaderError when every detected joint lies in ``[0, 1]^2`` (normalised
        coordinates, not pixels)."""
        detected = _normalised(people)
        if detected >= 2:
            raise ReaderError(
                f"{self.source}: frame {number}: all {detected} detected joints have x, y in "
                "[0, 1]: normalised coordinates? expected pixels (x right, y down in the "
                "camera's image)"
            )
        present = [v for v, name in enumerate(self.names) if name in people]
        candidates = candidates or {}
        per_view, extra = [], []
        for v in present:
            pose = np.array(people[self.names[v]], dtype=np.float64, copy=True)
            self._drop_outside(pose, v, number)
            per_view.append(pose)
            found = candidates.get(self.names[v])
            if found is not None:  # outside the image: dropped, as the people's joints are
                width, height = self._sizes[v]
                found = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in found]
                found = [
                    c[(c[:, 0] >= 0) & (c[:, 1] >= 0) & (c[:, 0] < width) & (c[:, 1] < height)]
                    for c in found
                ]
            extra.append(found)
        evidence = evidence_from_people(
            per_view,
            self.skeleton,
            min_score=self.min_score,
            source=f"{self.source}: frame {number}",
            dtype=self.dtype,
            candidates=extra if candidates else None,
        )
        return Frame(
            cameras=self.cameras[torch.as_tensor(present, dtype=torch.long)],
            evidence=evidence,
            poses=None,
            space_center=self.space_center.clone(),
            space_size=self.space_size.clone(),
            view_names=[self.names[v] for v in present],
            index=int(number),
            source=self.source,
        )

    def _drop_outside(self, pose: np.ndarray, v: int, number: int) -> None:
        """Score 0 (so no midpoint is built from them either) for the detected joints of
        ``pose [P, J, 3]`` outside camera ``v``'s image: a detector's or a calibration's
        error."""
        x, y, score = pose[..., 0], pose[..., 1], pose[..., 2]
        width, height = self._sizes[v]
        outside = (score >= self.min_score) & (score > 0)
        outside &= (x < 0) | (y < 0) | (x >= width) | (y >= height)
        if not outside.any():
            return
        if self.first_dropped is None:
            p, j = (int(i[0]) for i in np.nonzero(outside))
            self.first_dropped = (
                f"frame {number}, view {self.names[v]!r}, person {p}, {self._joints[j]} at "
                f"({x[p, j]:.1f}, {y[p, j]:.1f}) px in a {width:g} x {height:g} image"
            )
        self.dropped += int(outside.sum())
        score[outside] = 0.0

    @property
    def view_names(self) -> list[str]:
        """The used cameras' names (as a frame names its views)."""
        return list(self.names)

    def outside_warning(self) -> str | None:
        """The warning for the joints dropped so far outside their image (``None`` if none)."""
        if not self.dropped:
            return None
        return (
            f"{self.source}: {self.dropped} detected joint(s) lie outside their camera's image "
            f"and were dropped (first: {self.first_dropped}); check that the views are named as "
            "the calibration's cameras and that the detections are in pixels"
        )


def _read_rig(rig, image_size, dtype) -> tuple[Rig, str]:
    """The rig (read where it is a file or a shipped name) and how messages name it."""
    if isinstance(rig, Rig):
        return rig, "the rig"
    return read_rig_or_shipped(rig, image_size=image_size, dtype=dtype), str(rig)


def _rig_settings(detections, rig_source: str, min_score, space_center, space_size) -> dict:
    """The keyword arguments of a :class:`UserRig` over ``detections``: the settings, and how
    its messages name the files (the detections' source and the rig's)."""
    return {
        "min_score": min_score,
        "space_center": space_center,
        "space_size": space_size,
        "source": detections.source,
        "rig_source": rig_source,
    }


class UserFrames(UserRig):
    """A user's sequence as :class:`~mvgnn.data.frame.Frame` s, read one frame at a time as
    it is iterated (a recording of any length holds one frame in memory): the lazy twin of
    :func:`load_user_frames`, which ``mvgnn-infer`` uses too.

    It is also the rig for :meth:`mvgnn.PosePipeline.shipped` ``(rig=...)`` (its cameras,
    capture space and view names). A view whose file cannot be read is left out of its frame
    with a warning naming the file; a camera lacking frames is named in one warning when the
    sequence is opened.

    Args:
        rig: a :class:`~mvgnn.geometry.Rig`, a calibration file or a shipped rig's name.
        detections: a detections file or an OpenPose / MMPose folder
            (:func:`~mvgnn.data.readers.open_detections`) or an opened
            :class:`~mvgnn.data.readers.DetectionStream`.
        rig_image_size: ``(w, h)`` px for a calibration format that does not store it.
        skeleton: the detections' joint set (default: told from the files).
        min_score, space_center, space_size, dtype: as for :class:`UserRig`.
    """

    def __init__(
        self,
        rig: Rig | str | os.PathLike,
        detections: DetectionStream | str | os.PathLike,
        *,
        rig_image_size=None,
        skeleton: str | None = None,
        min_score: float = 0.05,
        space_center=None,
        space_size=None,
        dtype: torch.dtype = torch.float32,
    ):
        if not isinstance(detections, DetectionStream):
            detections = open_detections(detections, skeleton=skeleton)
        self.detections = detections
        rig, rig_source = _read_rig(rig, rig_image_size, dtype)
        settings = _rig_settings(detections, rig_source, min_score, space_center, space_size)
        super().__init__(rig, detections.views, detections.skeleton, **settings, dtype=dtype)
        for line in detections.report():
            if not line.split(": ", 1)[1].startswith("all "):
                warnings.warn(
                    f"{detections.source}: {line}; those frames have the other views", stacklevel=2
                )

    def __len__(self) -> int:
        return len(self.detections)

    def __iter__(self):
        for detected in self.detections:
            for problem in detected.problems:
                warnings.warn(f"{problem}; that view is left out of the frame", stacklevel=2)
            yield self.frame(detected.number, detected.people, detected.candidates)


def load_user_frames(
    rig: Rig | str | os.PathLike,
    detections: DetectionSequence | str | os.PathLike,
    *,
    min_score: float = 0.05,
    space_center=None,
    space_size=None,
    dtype: torch.dtype = torch.float32,
) -> list[Frame]:
    """One :class:`~mvgnn.data.frame.Frame` per frame of a user's detections, all in memory
    (:class:`UserRig` over :func:`~mvgnn.data.readers.open_detections` builds them one at a
    time, as ``mvgnn-infer`` does).

    Args:
        rig: a :class:`~mvgnn.geometry.Rig`, the path of a calibration file, or a shipped
            rig's name (``"shelf"``, ``"campus"``).
        detections: a :class:`~mvgnn.data.readers.DetectionSequence` or the path of a
            detections file / OpenPose or MMPose folder.
        min_score, space_center, space_size, dtype: as for :class:`UserRig`.

    Views are matched to the rig's cameras **by name** (:class:`UserRig`); a camera with no
    data in a frame is left out of that frame (one warning per such camera names the
    frames). One warning per call says how many joints were dropped for lying outside their
    image. A file that cannot be read raises its :class:`~mvgnn.data.readers.ReaderError`
    (``mvgnn-infer`` leaves that view out of that frame instead, and goes on).

    Returns frames with ``poses=None`` (no ground truth), ``view_names`` the views present,
    ``index`` the frame's number and ``source`` the detections' path.
    """
    if not isinstance(detections, DetectionSequence):
        user = UserFrames(
            rig,
            open_detections(detections, strict=True),
            min_score=min_score,
            space_center=space_center,
            space_size=space_size,
            dtype=dtype,
        )
        out = list(user)
    else:
        rig, rig_source = _read_rig(rig, None, dtype)
        settings = _rig_settings(detections, rig_source, min_score, space_center, space_size)
        user = UserRig(rig, detections.views, detections.skeleton, **settings, dtype=dtype)
        out = [
            user.frame(index, dict(zip(detections.views, people, strict=True)))
            for index, people in zip(detections.indices, detections.frames, strict=True)
        ]
    if user.outside_warning():
        warnings.warn(user.outside_warning(), stacklevel=2)
    return out


def frames_to_detections(
    frames: Sequence[Frame], skeleton: str = "canonical15"
) -> DetectionSequence:
    """The 2D people of frames whose evidence is grouped (``evidence.keypoint_group``).

    Each group of a view becomes one person (groups renumbered ``0..`` in id order); a joint
    the group lacks gets the row (0, 0, 0), "not detected"; of two candidates of one joint in
    a group the higher-scoring one is kept. Ungrouped candidates (group ``-1``, e.g. scattered
    false positives) are left out: a top-down detector gives people, not loose joints. The
    centre table is not written (in canonical15 the centres are the hip_centre candidates).

    Args:
        frames: frames sharing their views (``view_names``, or ``"0".."V-1"`` where unset).
        skeleton: the evidence's joint set (no conversion is made), one of
            :data:`~mvgnn.data.readers.DETECTION_SKELETONS`.

    Returns the sequence (``indices`` the frames' ``index``, ``source`` the first frame's).
    """
    frames = list(frames)
    if not frames:
        raise ValueError("frames_to_detections: frames is empty, expected at least one frame")
    if skeleton not in DETECTION_SKELETONS:
        raise ValueError(
            f"frames_to_detections: skeleton {skeleton!r}, expected one of {DETECTION_SKELETONS}"
        )
    num_joints = get_skeleton(skeleton).num_joints

    def views_of(frame: Frame) -> list[str]:
        if frame.view_names is not None:
            return [str(name) for name in frame.view_names]
        return [str(v) for v in range(frame.num_views)]

    views = views_of(frames[0])
    out = []
    for i, frame in enumerate(frames):
        ev = frame.evidence
        if views_of(frame) != views:
            raise ValueError(
                f"frames_to_detections: frame {i} has views {views_of(frame)}, expected {views}"
            )
        if ev.joints != skeleton:
            raise ValueError(
                f"frames_to_detections: frame {i} has evidence in {ev.joints!r}, expected "
                f"{skeleton!r} (no conversion is made)"
            )
        if ev.keypoint_group is None:
            raise ValueError(
                f"frames_to_detections: frame {i} has no 2D people (evidence.keypoint_group "
                "is None)"
            )
        table = ev.keypoints.detach().cpu().double().numpy()
        view = ev.keypoint_view.cpu().numpy()
        joint = ev.keypoint_joint.cpu().numpy()
        group = ev.keypoint_group.cpu().numpy()
        per_view = []
        for v in range(len(views)):
            mine = np.flatnonzero((view == v) & (group >= 0))
            ids, person = np.unique(group[mine], return_inverse=True)
            # Highest score first within each (person, joint): np.unique keeps the first.
            order = np.lexsort((-table[mine, 2], joint[mine], person))
            key = person[order] * num_joints + joint[mine][order]
            _, first = np.unique(key, return_index=True)
            chosen = order[first]
            people = np.zeros((len(ids), num_joints, 3))
            people[person[chosen], joint[mine][chosen]] = table[mine][chosen]
            people[..., 2] = people[..., 2].clip(0.0, 1.0)
            per_view.append(people)
        out.append(per_view)
    return DetectionSequence(
        skeleton, views, out, [int(f.index) for f in frames], frames[0].source or "frames"
    )
