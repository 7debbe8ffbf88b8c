"""Centre detection: :func:`centre_ap`, the VoxelPose AP machinery of
:mod:`~mvgnn.metrics.voxelpose` on 3D human centres ``[P, 3]`` (the official code of Wu et al.
scores its centres this way, with the root joint as the only joint)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mvgnn.metrics.voxelpose import AP_THRESHOLDS_MM, RECALL_THRESHOLD_MM, DetectionResult, pose_ap

__all__ = ["centre_ap"]


def centre_ap(
    centres: Sequence,
    scores: Sequence,
    ground_truth: Sequence,
    *,
    thresholds: Sequence[float] = AP_THRESHOLDS_MM,
    recall_threshold: float = RECALL_THRESHOLD_MM,
) -> DetectionResult:
    """:func:`pose_ap` on 3D centres: per frame ``[P, 3]`` predictions and ``[G, 3]`` (or a
    dict id -> ``[3]``) ground truth; the error is the Euclidean distance (mm)."""

    def as_joint(frame):
        if isinstance(frame, Mapping):
            return {k: np.asarray(v, np.float64).reshape(1, 3) for k, v in frame.items()}
        return np.asarray(frame, np.float64).reshape(-1, 1, 3)

    return pose_ap(
        [as_joint(c) for c in centres],
        scores,
        [as_joint(g) for g in ground_truth],
        thresholds=thresholds,
        recall_threshold=recall_threshold,
        name="centre",
    )
