"""Scoring person localisation (MMG + triangulation or CRG) on a list of frames.

Shared by ``mvgnn-eval`` and the experiment scripts, so every table row is computed by the
same code: the matcher's clustering (precision / recall / F1 of same-person candidate pairs
against the ground-truth association), the centres it yields (centre AP at 25..150 mm, mAR,
MPJPE, recall@500) and, with a refiner, the CRG queries per frame.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import torch

from mvgnn.data.frame import Frame
from mvgnn.metrics import MatchingScores, centre_ap, matching_scores_from_labels
from mvgnn.models.association import label_centres_by_ground_truth
from mvgnn.skeletons import mid_hip

__all__ = ["ground_truth_centres", "localization_metrics", "with_centre_labels"]


def ground_truth_centres(frame: Frame) -> torch.Tensor:
    """The frame's ground-truth person centres (mid-hips) ``[P, 3]`` mm, finite ones only."""
    if frame.poses is None or frame.poses.shape[0] == 0:
        return torch.zeros(0, 3)
    roots = mid_hip(frame.poses, frame.pose_joints)
    return roots[torch.isfinite(roots).all(-1)]


def with_centre_labels(frame: Frame, max_px: float = 50.0) -> Frame:
    """The frame with its centre candidates labelled by ground-truth person where unknown
    (real detections): the nearest projected root within ``max_px``."""
    if frame.evidence.centre_person is not None:
        return frame
    labels = label_centres_by_ground_truth(
        frame.evidence.centres, frame.evidence.centre_view, ground_truth_centres(frame),
        frame.cameras, max_px,
    )  # fmt: skip
    return replace(frame, evidence=replace(frame.evidence, centre_person=labels))


def localization_metrics(frames: list[Frame], matcher, refiner=None) -> dict[str, float]:
    """Centre and matching metrics of ``matcher`` (an MMG module, any matcher) on ``frames``,
    its centres refined by ``refiner`` (a CRG / MLP-Baseline module) when given.

    Returns the :meth:`~mvgnn.metrics.DetectionResult.as_dict` entries plus
    ``match_precision``, ``match_recall``, ``match_f1`` (%), ``queries_per_frame`` (with a
    refiner) and ``ms_per_frame`` (matching, triangulation and refinement, this machine).
    """
    centres, scores, truth, queries = [], [], [], []
    match, elapsed = MatchingScores(0, 0, 0), 0.0
    for frame in frames:
        frame = with_centre_labels(frame)
        start = time.perf_counter()
        with torch.inference_mode():
            association = matcher.associate(frame)
            proposals = matcher.localize(frame, association)
            if refiner is not None:
                refined = refiner.refine(frame, proposals)
                c, s = refined.centres, refined.scores
                queries.append(int(refined.queries))
            else:
                c, s = proposals.centres, proposals.scores
        elapsed += time.perf_counter() - start
        match += matching_scores_from_labels(
            association.labels.numpy(), association.graph.person_index.numpy()
        )
        centres.append(c.double().numpy().reshape(-1, 3))
        scores.append(s.double().numpy().reshape(-1))
        truth.append(ground_truth_centres(frame).double().numpy())
    return centre_ap(centres, scores, truth).as_dict() | {
        "match_precision": match.precision,
        "match_recall": match.recall,
        "match_f1": match.f1,
        "queries_per_frame": float(np.mean(queries)) if queries else float("nan"),
        "ms_per_frame": 1e3 * elapsed / max(len(frames), 1),
    }
