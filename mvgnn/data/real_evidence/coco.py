"""Top-down COCO-17 poses as evidence: :func:`evidence_from_coco`,
:func:`evidence_from_voxelpose_predictions` and the evidence of 2D people
:func:`_people_evidence` (see :mod:`mvgnn.data.real_evidence`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from mvgnn.data.frame import Evidence2D
from mvgnn.data.real_evidence.common import (
    CANONICAL,
    COCO17,
    HIP_CENTRE,
    _empty_evidence,
    _with_centres,
)

__all__ = ["COCO_HEAD_MODES", "evidence_from_coco", "evidence_from_voxelpose_predictions"]

#: canonical definition), ``"nose"`` the nose, ``"auto"`` the ear midpoint where both ears
#: score at least ``ear_min_score``, else the nose.
COCO_HEAD_MODES = ("ears", "nose", "auto")


def _coco_to_canonical(pose: np.ndarray, head: str, ear_min_score: float) -> np.ndarray:
    """``[P, 17, 3]`` COCO (x, y, score) -> ``[P, 15, 3]`` canonical15."""
    idx = COCO17.indices

    def mid(a: str, b: str) -> np.ndarray:
        pa, pb = pose[:, COCO17.index(a)], pose[:, COCO17.index(b)]
        xy = (pa[:, :2] + pb[:, :2]) / 2
        return np.concatenate([xy, np.minimum(pa[:, 2:], pb[:, 2:])], axis=1)

    ears = mid("left_ear", "right_ear")
    nose = pose[:, COCO17.index("nose")]
    if head == "ears":
        head_centre = ears
    elif head == "nose":
        head_centre = nose
    else:
        both = ears[:, 2:] >= ear_min_score
        head_centre = np.where(both, ears, nose)
    centres = [mid("left_shoulder", "right_shoulder"), head_centre, mid("left_hip", "right_hip")]
    limbs = pose[:, list(idx(CANONICAL.joints[3:]))]
    return np.concatenate([np.stack(centres, axis=1), limbs], axis=1)


def evidence_from_coco(
    preds: Sequence[np.ndarray],
    *,
    head: str = "auto",
    ear_min_score: float = 0.3,
    min_score: float = 0.0,
    source: str = "coco",
    dtype: torch.dtype = torch.float32,
) -> Evidence2D:
    """The canonical15 evidence of top-down COCO-17 poses, one array ``[P_v, 17, 3]``
    (x px, y px, score) per view.

    Each detected person gives 15 candidates (fewer with ``min_score`` > 0): the 12 limb
    joints as detected, shoulder_centre and hip_centre the midpoints of its shoulders and
    hips, head_centre by ``head`` (:data:`COCO_HEAD_MODES`); a midpoint scores the minimum
    of its two ends. The centres are the hip_centre candidates. ``extras["keypoint_group"]
    [K]`` and ``extras["centre_group"] [C]`` give the detection index within its view (so
    :class:`~mvgnn.data.heatmaps.SigmaRule` sizes its Gaussians by the detection's extent),
    as do the ``keypoint_group`` / ``centre_group`` fields; ``keypoint_person`` stays
    unknown (``None``): a detection is not a ground-truth person.
    """
    if head not in COCO_HEAD_MODES:
        raise ValueError(f"evidence_from_coco: head {head!r}, expected one of {COCO_HEAD_MODES}")
    people = []
    for v, pred in enumerate(preds):
        where = f"{source}: view {v}"
        pose = np.asarray(pred, dtype=np.float64)
        if pose.ndim != 3 or pose.shape[1:] != (COCO17.num_joints, 3):
            raise ValueError(
                f"{where}: poses have shape {pose.shape}, expected [P, 17, 3] (COCO-17 x, y, score)"
            )
        if not np.isfinite(pose).all():
            raise ValueError(f"{where}: a pose has a NaN or infinite value")
        people.append(_coco_to_canonical(pose, head, ear_min_score))  # [P, 15, 3]
    return _people_evidence(people, min_score, dtype)


def _people_evidence(people: Sequence[np.ndarray], min_score: float, dtype) -> Evidence2D:
    """canonical15 evidence of 2D people, one ``[P_v, 15, 3]`` (x, y, score) array per view:
    each joint scoring at least ``min_score`` a candidate grouped by its person's index in
    the view (``keypoint_group``, also in ``extras`` for
    :class:`~mvgnn.data.heatmaps.SigmaRule`), the hip_centre candidates the centres."""
    rows, views, joints, groups = [], [], [], []
    for v, pose in enumerate(people):
        person, joint = np.meshgrid(
            np.arange(pose.shape[0]), np.arange(CANONICAL.num_joints), indexing="ij"
        )
        flat = pose.reshape(-1, 3)
        keep = flat[:, 2] >= min_score
        rows.append(flat[keep])
        views.append(np.full(int(keep.sum()), v))
        joints.append(joint.reshape(-1)[keep])
        groups.append(person.reshape(-1)[keep])
    if not rows:
        empty = _empty_evidence(0, dtype, {})
        empty.keypoint_group = empty.centre_group = torch.zeros(0, dtype=torch.long)
        return empty
    table = torch.as_tensor(np.concatenate(rows).reshape(-1, 3), dtype=dtype)
    table[:, 2].clamp_(0.0, 1.0)
    keypoint_view = torch.as_tensor(np.concatenate(views), dtype=torch.long)
    keypoint_joint = torch.as_tensor(np.concatenate(joints), dtype=torch.long)
    keypoint_group = torch.as_tensor(np.concatenate(groups), dtype=torch.long)
    is_centre = keypoint_joint == HIP_CENTRE
    extras = {"keypoint_group": keypoint_group, "centre_group": keypoint_group[is_centre]}
    return _with_centres(table, keypoint_view, keypoint_joint, len(people), extras, keypoint_group)


def evidence_from_voxelpose_predictions(
    predictions: Mapping[tuple[int, int], np.ndarray],
    frame: int,
    cameras: Sequence[int],
    **kwargs,
) -> Evidence2D:
    """:func:`evidence_from_coco` of one frame of
    :func:`~mvgnn.data.readers.read_voxelpose_predictions` (``{(frame, camera): [P, 17, 3]}``),
    views in the order of ``cameras``; a camera with no entry has no detections."""
    empty = np.zeros((0, COCO17.num_joints, 3))
    preds = [predictions.get((frame, camera), empty) for camera in cameras]
    kwargs.setdefault("source", f"VoxelPose predictions, frame {frame}")
    return evidence_from_coco(preds, **kwargs)
