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
from collections.abc import Sequence

import numpy as np
import torch

from mvgnn.data.frame import Frame
from mvgnn.data.readers import (
    DETECTION_SKELETONS,
    DetectionSequence,
    ReaderError,
    read_detections,
    read_rig_or_shipped,
)
from mvgnn.data.real_evidence import evidence_from_people
from mvgnn.geometry import Rig
from mvgnn.skeletons import get_skeleton

__all__ = ["frames_to_detections", "load_user_frames"]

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


def _check_pixels(detections: DetectionSequence, source: str) -> None:
    """Raise if every detected joint lies in [0, 1] x [0, 1]: normalised coordinates (as
    some tools and 4D-Association's files store them) would all land in the top-left pixel
    and make nonsense 3D poses without any other sign of trouble."""
    detected = 0
    for people in detections.frames:
        for pose in people:
            seen = pose[..., 2] > 0
            if seen.any():
                if np.abs(pose[..., :2][seen]).max() > 1.0:
                    return  # one joint beyond 1 px: pixels
                detected += int(seen.sum())
    if detected >= 2:
        raise ReaderError(
            f"{source}: all {detected} detected joints have x, y in [0, 1]: normalised "
            "coordinates? expected pixels (x right, y down in the camera's image)"
        )


def load_user_frames(
    rig: Rig | str | os.PathLike,
    detections: DetectionSequence | str | os.PathLike,
    *,
    min_score: float = 0.05,
    space_center=None,
    space_size=None,
    dtype: torch.dtype = torch.float32,
) -> list[Frame]:
    """One :class:`~mvgnn.data.frame.Frame` per frame of a user's detections.

    Args:
        rig: a :class:`~mvgnn.geometry.Rig`, the path of a calibration file, or a shipped
            rig's name (``"shelf"``, ``"campus"``).
        detections: a :class:`~mvgnn.data.readers.DetectionSequence` or the path of a
            detections file / OpenPose folder.
        min_score: joints scoring below it are dropped (see
            :func:`~mvgnn.data.real_evidence.evidence_from_people`).
        space_center, space_size: the capture space ``[3]`` (mm, world); each defaults to
            :func:`~mvgnn.data.synthetic.capture_space_from_cameras` of the used cameras.
        dtype: float dtype of the cameras and pixel tables.

    Views are matched to the rig's cameras **by name**: the detections may name a subset of
    the cameras, in any order; the frames hold the detected views in the rig's order. A
    detected joint outside its camera's image (``x < 0``, ``y < 0``, ``x >= width`` or
    ``y >= height`` px) is a detector's or a calibration's error: it is dropped (scored 0,
    so no midpoint is built from it either), and one warning per call says how many were.

    Returns frames with ``poses=None`` (no ground truth), ``view_names`` the used views,
    ``index`` from the detections and ``source`` the detections' path.

    Raises:
        ReaderError: a detected view that the rig lacks (naming the rig's cameras), fewer
            than 2 views, or detections whose every detected joint lies in ``[0, 1]^2``
            (coordinates normalised by the image size, not pixels).
        ValueError: ``min_score`` outside [0, 1], a bad ``space_center`` / ``space_size``.
    """
    if not 0.0 <= float(min_score) <= 1.0:  # NaN fails too
        raise ValueError(f"load_user_frames: min_score = {min_score}, expected in [0, 1]")
    rig_source = "the rig"
    if not isinstance(rig, Rig):
        rig_source = str(rig)
        rig = read_rig_or_shipped(rig, dtype=dtype)
    if not isinstance(detections, DetectionSequence):
        detections = read_detections(detections)
    source = detections.source
    unknown = [name for name in detections.views if name not in rig.names]
    if unknown:
        raise ReaderError(
            f"{source}: view {unknown[0]!r} is not a camera of {rig_source}; its cameras are "
            f"{rig.names}"
        )
    used = [v for v, name in enumerate(rig.names) if name in detections.views]
    if len(used) < MIN_VIEWS:
        raise ReaderError(
            f"{source}: {len(used)} view(s) {detections.views}, expected at least {MIN_VIEWS} "
            "cameras to triangulate from"
        )
    names = [rig.names[v] for v in used]
    order = [detections.views.index(name) for name in names]
    cameras = rig.cameras[torch.as_tensor(used)].to(dtype)

    if space_center is None or space_size is None:
        from mvgnn.data.synthetic import capture_space_from_cameras

        try:
            center, size = capture_space_from_cameras(cameras)
        except ValueError as err:
            raise ValueError(
                f"load_user_frames: cannot infer the capture space of {rig_source} ({err}); "
                "pass space_center and space_size (mm)"
            ) from None
    if space_center is not None:
        center = _space_vector(space_center, "space_center", positive=False)
    if space_size is not None:
        size = _space_vector(space_size, "space_size", positive=True)

    sizes = cameras.image_size.cpu().double().numpy()  # [V, 2] (width, height) px
    _check_pixels(detections, source)
    joints = get_skeleton(detections.skeleton).joints
    dropped, first = 0, None
    frames = []
    for index, people in zip(detections.indices, detections.frames, strict=True):
        per_view = []
        for v, k in enumerate(order):
            pose = people[k].copy()
            x, y, score = pose[..., 0], pose[..., 1], pose[..., 2]
            width, height = sizes[v]
            outside = (score >= min_score) & (score > 0)
            outside &= (x < 0) | (y < 0) | (x >= width) | (y >= height)
            if outside.any():
                if first is None:
                    p, j = (int(i[0]) for i in np.nonzero(outside))
                    first = (
                        f"frame {index}, view {names[v]!r}, person {p}, {joints[j]} at "
                        f"({x[p, j]:.1f}, {y[p, j]:.1f}) px in a {width:g} x {height:g} image"
                    )
                dropped += int(outside.sum())
                score[outside] = 0.0
            per_view.append(pose)
        evidence = evidence_from_people(
            per_view,
            detections.skeleton,
            min_score=min_score,
            source=f"{source}: frame {index}",
            dtype=dtype,
        )
        frames.append(
            Frame(
                cameras=cameras,
                evidence=evidence,
                poses=None,
                space_center=center.clone(),
                space_size=size.clone(),
                view_names=list(names),
                index=int(index),
                source=str(source),
            )
        )
    if dropped:
        warnings.warn(
            f"{source}: {dropped} detected joint(s) lie outside their camera's image and were "
            f"dropped (first: {first}); check that the views are named as the calibration's "
            "cameras and that the detections are in pixels",
            stacklevel=2,
        )
    return frames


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
