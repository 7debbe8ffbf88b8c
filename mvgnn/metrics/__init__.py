"""Evaluation metrics of multi-person 3D pose estimation (numpy; knows nothing of models).

* :func:`pose_ap` — the VoxelPose protocol (``lib/dataset/panoptic.py::evaluate``): AP and
  recall at MPJPE thresholds 25, 50, ..., 150 mm (their means: mAP, mAR), MPJPE of the
  predictions matched within 500 mm, recall@500. The AP is VoxelPose's ``_eval_list_to_ap``
  replicated exactly, epsilons and precision envelope included, so a perfect result reads
  99.998, not 100.
* :func:`centre_ap` — the same machinery on 3D human centres ``[P, 3]`` (the official code of
  Wu et al. scores its centres this way, with the root joint as the only joint).
* :func:`shelf_pcp3d` — Shelf / Campus PCP3D as VoxelPose's ``lib/dataset/shelf.py::evaluate``.
* :func:`matching_scores` — precision / recall / F1 of same-person pairs (MMG edges).

Units: positions and errors in mm; AP, recall, PCP, precision, F1 in percent.
Inputs are per frame: predictions ``[P, J, 3]`` with scores ``[P]``; ground truth ``[G, J, 3]``
or a dict person id -> ``[J, 3]``.
"""

from mvgnn.metrics.centres import centre_ap
from mvgnn.metrics.matching import (
    MatchingScores,
    matching_scores,
    matching_scores_from_labels,
    pairs_from_edge_index,
    same_person_pairs,
)
from mvgnn.metrics.pcp import SHELF_PCP_LIMBS, PCPResult, shelf_pcp3d
from mvgnn.metrics.voxelpose import (
    AP_THRESHOLDS_MM,
    RECALL_THRESHOLD_MM,
    DetectionResult,
    average_precision,
    match_to_ground_truth,
    pose_ap,
)

__all__ = [
    "AP_THRESHOLDS_MM",
    "RECALL_THRESHOLD_MM",
    "SHELF_PCP_LIMBS",
    "DetectionResult",
    "MatchingScores",
    "PCPResult",
    "average_precision",
    "centre_ap",
    "match_to_ground_truth",
    "matching_scores",
    "matching_scores_from_labels",
    "pairs_from_edge_index",
    "pose_ap",
    "same_person_pairs",
    "shelf_pcp3d",
]
