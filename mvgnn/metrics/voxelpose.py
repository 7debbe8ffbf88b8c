"""The VoxelPose protocol (``lib/dataset/panoptic.py::evaluate``): AP and recall at MPJPE
thresholds 25, 50, ..., 150 mm (their means: mAP, mAR), MPJPE of the predictions matched
within 500 mm, recall@500 (:func:`pose_ap`, :class:`DetectionResult`). The AP is VoxelPose's
``_eval_list_to_ap`` replicated exactly (:func:`average_precision`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mvgnn.metrics._inputs import _gt_frame, _joint_errors, _points, _same_length, _scores

__all__ = [
    "AP_THRESHOLDS_MM",
    "RECALL_THRESHOLD_MM",
    "DetectionResult",
    "average_precision",
    "match_to_ground_truth",
    "pose_ap",
]

AP_THRESHOLDS_MM = (25.0, 50.0, 75.0, 100.0, 125.0, 150.0)
RECALL_THRESHOLD_MM = 500.0


def match_to_ground_truth(predictions, ground_truth, visible=None) -> tuple[np.ndarray, np.ndarray]:
    """Each prediction's nearest ground-truth person by MPJPE (VoxelPose's matching).

    Args:
        predictions: ``[P, J, 3]`` mm.
        ground_truth: ``[G, J, 3]`` mm, ``G >= 1``.
        visible: ``[G, J]`` bool; the MPJPE to a person averages over its visible joints
            only. Default: all joints. Each person needs one visible joint.

    Returns:
        ``gt_index [P]`` (int, the first on ties) and ``mpjpe [P]`` (mm; infinite for a
        prediction with a missing, i.e. non-finite, joint among the visible ones).
    """
    pred = _points(predictions, "predictions")
    gt = _points(ground_truth, "ground truth", pred.shape[1])
    vis = np.ones(gt.shape[:2], bool) if visible is None else np.asarray(visible, bool)
    if vis.shape != gt.shape[:2]:
        raise ValueError(f"visible: shape {vis.shape}, expected {gt.shape[:2]}")
    if len(gt) == 0 or not vis.any(axis=1).all():
        raise ValueError("ground truth: need at least one person, each with a visible joint")
    if len(pred) == 0:
        return np.zeros(0, int), np.zeros(0)
    dist = _joint_errors(pred[:, None], np.where(vis[..., None], gt, 0.0)[None])
    mpjpe = np.where(vis, dist, 0.0).sum(-1) / vis.sum(-1)  # [P, G]
    index = np.argmin(mpjpe, axis=1)
    return index, mpjpe[np.arange(len(pred)), index]


def average_precision(errors, scores, gt_ids, num_gt: int, threshold: float):
    """AP and recall at one error threshold: VoxelPose ``_eval_list_to_ap``, exactly.

    Predictions are taken by decreasing score (ties in input order); one is a true positive
    when its error is below ``threshold`` (strictly) and its ground-truth person was not
    taken yet. Precision is made non-increasing from the right, and AP is the area under
    that envelope over the recall steps; VoxelPose's ``+ 1e-5`` in both denominators is kept.

    Args:
        errors: ``[N]`` error of each prediction to its matched person (mm).
        scores: ``[N]`` confidence.
        gt_ids: ``[N]`` index of that person among all ``num_gt`` ground-truth people.

    Returns:
        ``(ap, recall)`` as fractions in [0, 1].
    """
    errors = np.asarray(errors, np.float64).reshape(-1)
    gt_ids = np.asarray(gt_ids, np.int64).reshape(-1)
    order = np.argsort(-np.asarray(scores, np.float64).reshape(-1), kind="stable")
    tp = np.zeros(len(order))
    taken: set[int] = set()
    for rank, k in enumerate(order):
        if errors[k] < threshold and gt_ids[k] not in taken:
            tp[rank] = 1
            taken.add(int(gt_ids[k]))
    fp = np.cumsum(1 - tp)
    tp = np.cumsum(tp)
    recall = tp / (num_gt + 1e-5)
    precision = tp / (tp + fp + 1e-5)
    precision = np.maximum.accumulate(precision[::-1])[::-1]
    precision = np.concatenate(([0], precision, [0]))
    recall = np.concatenate(([0], recall, [1]))
    steps = np.where(recall[1:] != recall[:-1])[0]
    ap = np.sum((recall[steps + 1] - recall[steps]) * precision[steps + 1])
    return float(ap), float(recall[-2])


@dataclass(frozen=True)
class DetectionResult:
    """AP / recall per threshold (percent), MPJPE (mm) and recall@500 (percent)."""

    thresholds: tuple[float, ...]
    ap: tuple[float, ...]
    recall: tuple[float, ...]
    mpjpe: float
    recall_500: float
    num_predictions: int
    num_ground_truth: int
    name: str = "pose"

    @property
    def mean_ap(self) -> float:
        return float(np.mean(self.ap))

    @property
    def mean_recall(self) -> float:
        return float(np.mean(self.recall))

    def as_dict(self) -> dict[str, float]:
        out = {f"AP@{t:g}": a for t, a in zip(self.thresholds, self.ap, strict=True)}
        out["mAP"] = self.mean_ap
        out |= {f"AR@{t:g}": r for t, r in zip(self.thresholds, self.recall, strict=True)}
        out |= {"mAR": self.mean_recall, "MPJPE": self.mpjpe, "recall@500": self.recall_500}
        return out

    def __str__(self) -> str:
        head = "".join(f"{t:>8g}" for t in self.thresholds)
        lines = [
            f"{self.name}: {self.num_predictions} predictions, {self.num_ground_truth} people",
            f"{'threshold (mm)':<16}{head}{'mean':>8}",
            f"{'AP (%)':<16}" + "".join(f"{a:8.2f}" for a in self.ap) + f"{self.mean_ap:8.2f}",
            f"{'recall (%)':<16}"
            + "".join(f"{r:8.2f}" for r in self.recall)
            + f"{self.mean_recall:8.2f}",
            f"MPJPE {self.mpjpe:.2f} mm (matched within 500 mm), recall@500 "
            f"{self.recall_500:.2f} %",
        ]
        return "\n".join(lines)


def pose_ap(
    predictions: Sequence,
    scores: Sequence,
    ground_truth: Sequence,
    *,
    visible: Sequence | None = None,
    thresholds: Sequence[float] = AP_THRESHOLDS_MM,
    recall_threshold: float = RECALL_THRESHOLD_MM,
    name: str = "pose",
) -> DetectionResult:
    """VoxelPose's Panoptic protocol over a sequence of frames.

    Per frame, every prediction is matched to the ground-truth person with the smallest
    MPJPE (several predictions may pick one person); over all frames, :func:`average_precision`
    at each threshold, MPJPE = mean error of the predictions that are, by decreasing score,
    the first to reach a person within ``recall_threshold``, and recall@500 = share of people
    reached by any prediction within it.

    As in VoxelPose, a frame without ground truth is skipped, so its predictions count as
    neither true nor false positives.

    Args:
        predictions: per frame ``[P, J, 3]`` mm.
        scores: per frame ``[P]``.
        ground_truth: per frame ``[G, J, 3]`` mm or a dict id -> ``[J, 3]``; NaN joints are
            treated as not visible, and a person without a visible joint is left out.
            Non-finite predicted joints are missing: such a prediction's MPJPE is infinite.
        visible: optional per frame ``[G, J]`` bool (dict ground truth: dict id -> ``[J]``).
        thresholds: MPJPE thresholds (mm) of the AP / recall columns.
    """
    frames = _same_length(
        ("predictions", predictions),
        ("scores", scores),
        ("ground_truth", ground_truth),
        ("visible", visible),
    )
    errors, confidences, gt_ids = [], [], []
    num_gt = num_pred = 0
    for f in range(frames):
        ids, gt = _gt_frame(ground_truth[f], f"ground truth, frame {f}")
        vis = np.isfinite(gt).all(-1)
        if visible is not None and ids:
            given = visible[f]
            given = [given[i] for i in ids] if isinstance(given, Mapping) else given
            given = np.asarray(given, bool)
            if given.shape != vis.shape:
                raise ValueError(f"visible, frame {f}: shape {given.shape}, expected {vis.shape}")
            vis &= given
        keep = vis.any(-1)
        gt, vis = gt[keep], vis[keep]
        if len(gt) == 0:
            continue
        pred = _points(predictions[f], f"predictions, frame {f}")
        conf = _scores(scores[f], len(pred), f"scores, frame {f}")
        if len(pred) and pred.shape[1] != gt.shape[1]:
            raise ValueError(
                f"frame {f}: predictions have {pred.shape[1]} joints, ground truth {gt.shape[1]}"
            )
        index, err = match_to_ground_truth(pred.reshape(-1, *gt.shape[1:]), gt, vis)
        errors.append(err)
        confidences.append(conf)
        gt_ids.append(index + num_gt)
        num_gt += len(gt)
        num_pred += len(pred)
    if num_gt == 0:
        raise ValueError("no ground-truth person in any frame")
    errors = np.concatenate(errors) if errors else np.zeros(0)
    confidences = np.concatenate(confidences) if confidences else np.zeros(0)
    gt_ids = np.concatenate(gt_ids) if gt_ids else np.zeros(0, int)

    aps, recalls = zip(
        *(average_precision(errors, confidences, gt_ids, num_gt, t) for t in thresholds),
        strict=True,
    )
    order = np.argsort(-confidences, kind="stable")
    reached: set[int] = set()
    matched = []
    for k in order:
        if errors[k] < recall_threshold and gt_ids[k] not in reached:
            matched.append(errors[k])
            reached.add(int(gt_ids[k]))
    return DetectionResult(
        thresholds=tuple(float(t) for t in thresholds),
        ap=tuple(100 * a for a in aps),
        recall=tuple(100 * r for r in recalls),
        mpjpe=float(np.mean(matched)) if matched else float("inf"),
        recall_500=100 * len(reached) / num_gt,
        num_predictions=num_pred,
        num_ground_truth=num_gt,
        name=name,
    )
