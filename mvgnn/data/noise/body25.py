"""Real BODY_25 detections in canonical15: the one BODY_25 joint standing for each canonical
joint (:data:`BODY25_TO_CANONICAL15_CANDIDATES`) and :func:`canonical15_candidates` (see
:mod:`mvgnn.data.noise`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mvgnn.data.noise.model import (
    NUM_JOINTS,
)

__all__ = ["BODY25_TO_CANONICAL15_CANDIDATES", "canonical15_candidates"]

#: The one BODY_25 joint whose candidates stand for each canonical15 joint (canonical order):
#: Neck -> shoulder_centre, LEar -> head_centre, MidHip -> hip_centre, limbs by name. For the
#: head, the left ear fits the Shelf ground-truth head centre best among Nose, LEar, REar on
#: frames 0-149 (nearest-candidate median 22.8 / 39.7 / 56.7 px, missed within 50 px
#: 24 % / 35 % / 56 %; see experiments/results/noise_model.md).
BODY25_TO_CANONICAL15_CANDIDATES: tuple[int, ...] = (
    1, 18, 8,  # neck, left ear, mid hip
    5, 6, 7, 12, 13, 14,  # left shoulder, elbow, wrist, hip, knee, ankle
    2, 3, 4, 9, 10, 11,  # right ones
)  # fmt: skip


def canonical15_candidates(joints: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """One view's BODY_25 candidates as canonical15 candidates, candidate by candidate.

    Args:
        joints: 25 arrays ``[n_j, 3]`` (x px, y px, score), e.g. ``OpenPoseFrame.joints``.

    Returns:
        ``(keypoints [K, 3], joint [K])``: the candidates of the BODY_25 joints of
        :data:`BODY25_TO_CANONICAL15_CANDIDATES`, grouped by canonical joint.
    """
    if len(joints) != 25:
        raise ValueError(
            f"canonical15_candidates: {len(joints)} joint arrays, expected 25 (BODY_25)"
        )
    chosen = [
        np.asarray(joints[b], dtype=np.float64).reshape(-1, 3)
        for b in BODY25_TO_CANONICAL15_CANDIDATES
    ]
    keypoints = np.concatenate(chosen, axis=0)
    joint = np.repeat(np.arange(NUM_JOINTS), [len(c) for c in chosen])
    return keypoints, joint
