"""Scoring person localisation (MMG + triangulation or CRG) and 3D poses on a list of frames.

Shared by ``mvgnn-eval`` and the experiment scripts, so every table row is computed by the
same code: the matcher's clustering (precision / recall / F1 of same-person candidate pairs
against the ground-truth association), the centres it yields (centre AP at 25..150 mm, mAR,
MPJPE, recall@500) and, with a refiner, the CRG queries per frame. :func:`pose_metrics` scores
a :class:`~mvgnn.pipeline.PosePipeline`'s poses before and after PRG (pose AP, mAR, MPJPE and,
on Shelf, PCP3D) and keeps them for ``predictions.json``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import torch

from mvgnn.data.frame import Frame
from mvgnn.data.predictions import FramePredictions
from mvgnn.metrics import (
    MatchingScores,
    centre_ap,
    matching_scores_from_labels,
    pose_ap,
    shelf_pcp3d,
)
from mvgnn.models.association import label_centres_by_ground_truth
from mvgnn.skeletons import get_mapping, mid_hip

__all__ = [
    "PoseEvaluation",
    "ground_truth_centres",
    "localisation_metrics",
    "pose_metrics",
    "progress",
    "with_centre_labels",
]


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
        frame.evidence.centres,
        frame.evidence.centre_view,
        ground_truth_centres(frame),
        frame.cameras,
        max_px,
    )
    return replace(frame, evidence=replace(frame.evidence, centre_person=labels))


def progress(frames, desc: str, enabled: bool, *, every: float = 10.0):
    """``frames`` with their progress shown when ``enabled``: a progress bar (tqdm, as
    Lightning's) where stderr is a terminal; otherwise (a log file, a pipe: a bar's redraws
    would flood it) a log line (``mvgnn.evaluation``, INFO) every ``every`` percent of the
    frames, with the time spent and left."""
    if not enabled:
        return frames
    import sys

    try:
        terminal = sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced by something without one, or closed
        terminal = False
    if terminal:
        from tqdm.auto import tqdm

        return tqdm(frames, desc=desc, unit="frame", leave=False)
    if not 0 < every <= 100:
        raise ValueError(f"progress: every={every}; expected a percentage in (0, 100]")
    import logging

    def logged():
        log = logging.getLogger(__name__)
        total = len(frames) if hasattr(frames, "__len__") else None
        start, shown = time.perf_counter(), 0
        for done, frame in enumerate(frames, 1):
            yield frame
            step = int(done * 100 / every // total) if total else 0
            if step > shown:
                shown, spent = step, time.perf_counter() - start
                left = spent / done * (total - done)
                log.info(
                    "%s: %d/%d frames (%d%%), %.1f s, ~%.0f s left",
                    desc,
                    done,
                    total,
                    100 * done // total,
                    spent,
                    left,
                )

    return logged()


def localisation_metrics(
    frames: list[Frame], matcher, refiner=None, *, show_progress: bool = False
) -> dict[str, float]:
    """Centre and matching metrics of ``matcher`` (an MMG module, any matcher) on ``frames``,
    its centres refined by ``refiner`` (a CRG / MLP-Baseline module) when given
    (``show_progress``: a progress bar over the frames).

    Returns the :meth:`~mvgnn.metrics.DetectionResult.as_dict` entries plus
    ``match_precision``, ``match_recall``, ``match_f1`` (%), ``queries_per_frame`` (with a
    refiner) and ``ms_per_frame`` (matching, triangulation and refinement, this machine).
    """
    centres, scores, truth, queries = [], [], [], []
    match, elapsed = MatchingScores(0, 0, 0), 0.0
    for frame in progress(frames, "centres", show_progress):
        frame = with_centre_labels(frame)
        start = time.perf_counter()
        with torch.inference_mode():
            association = matcher.associate(frame)
            proposals = matcher.localise(frame, association)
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


@dataclass
class PoseEvaluation:
    """What :func:`pose_metrics` measured.

    Attributes:
        metrics: ``pose/...`` (after PRG, or the initial poses without one) and
            ``initial/...`` entries of :meth:`~mvgnn.metrics.DetectionResult.as_dict`, on
            Shelf ``pcp/...`` and ``initial_pcp/...`` (actors and average), and
            ``ms_per_frame`` plus ``ms/<stage>`` (means over the frames, this machine).
        predictions: per frame, the final poses in the ground truth's joint set, for
            :func:`~mvgnn.data.predictions.write_predictions`.
        pcp: the Shelf :class:`~mvgnn.metrics.PCPResult` of the final poses (else ``None``).
    """

    metrics: dict[str, float]
    predictions: list[FramePredictions]
    pcp: object | None = None


def _to_ground_truth_joints(poses: np.ndarray, frame: Frame, mapping: str | None) -> np.ndarray:
    if frame.pose_joints == frame.evidence.joints:
        return poses
    if mapping is None:
        raise ValueError(
            f"pose_metrics: frame {frame.index} of {frame.source!r} has ground truth in "
            f"{frame.pose_joints!r} and poses in {frame.evidence.joints!r}: give the mapping "
            "(e.g. canonical15_to_shelf14_4da)"
        )
    mapped = np.asarray(get_mapping(mapping)(poses), dtype=np.float64)
    return mapped.reshape(poses.shape[0], frame.poses.shape[1], 3)


def pose_metrics(
    frames: list[Frame],
    pipeline,
    *,
    mapping: str | None = None,
    oracle_centres: bool = False,
    show_progress: bool = False,
) -> PoseEvaluation:
    """Pose metrics of ``pipeline`` (a :class:`~mvgnn.pipeline.PosePipeline`) on ``frames``.

    Args:
        mapping: the :func:`~mvgnn.skeletons.get_mapping` name from the poses' joints to the
            ground truth's where they differ (Shelf: the head rule, fixed in advance).
        oracle_centres: estimate the poses at the ground-truth roots instead of the
            pipeline's centres (the pose stage alone).
        show_progress: a progress bar over the frames.
    """
    final, initial, truth, kept = [], [], [], []
    timings: dict[str, list[float]] = {}
    for frame in progress(frames, "poses", show_progress):
        if frame.poses is not None:
            frame = with_centre_labels(frame)  # for the ground-truth matcher on real frames
        if oracle_centres:
            centres = ground_truth_centres(frame).to(frame.cameras.dtype)
            out = pipeline.poses_at(frame, centres)
        else:
            out = pipeline(frame)
        for stage, ms in out.milliseconds.items():
            timings.setdefault(stage, []).append(ms)
        scores = out.scores.double().numpy()
        poses = _to_ground_truth_joints(out.poses.double().numpy(), frame, mapping)
        start = _to_ground_truth_joints(out.initial.double().numpy(), frame, mapping)
        final.append((poses, scores))
        initial.append((start, scores))
        kept.append(FramePredictions(int(frame.index), poses, scores))
        people = frame.poses.double().numpy() if frame.poses is not None else np.zeros((0, 0, 3))
        ids = [] if frame.person_ids is None else frame.person_ids.tolist()
        truth.append({int(i): p for i, p in zip(ids or range(len(people)), people, strict=True)})
    metrics: dict[str, float] = {}
    pcp = None
    for prefix, rows in (("pose", final), ("initial", initial)):
        result = pose_ap([r[0] for r in rows], [r[1] for r in rows], truth)
        metrics |= {f"{prefix}/{k}": v for k, v in result.as_dict().items()}
    if frames and all(f.pose_joints == "shelf14" for f in frames):
        for prefix, rows in (("pcp", final), ("initial_pcp", initial)):
            result = shelf_pcp3d([r[0] for r in rows], truth)
            metrics |= {f"{prefix}/{k}": v for k, v in result.as_dict().items()}
            pcp = result if prefix == "pcp" else pcp
    for stage, values in timings.items():
        metrics[f"ms/{stage}"] = float(np.mean(values))
    metrics["ms_per_frame"] = float(sum(np.mean(v) for v in timings.values()))
    return PoseEvaluation(metrics, kept, pcp)
