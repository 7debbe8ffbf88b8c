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

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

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

AP_THRESHOLDS_MM = (25.0, 50.0, 75.0, 100.0, 125.0, 150.0)
RECALL_THRESHOLD_MM = 500.0

# (name, joint a, joint b) on Shelf-14; "hip_centre" is the mean of joints 2 and 3.
SHELF_PCP_LIMBS = (
    ("right lower leg", 0, 1),
    ("right upper leg", 1, 2),
    ("left upper leg", 3, 4),
    ("left lower leg", 4, 5),
    ("right lower arm", 6, 7),
    ("right upper arm", 7, 8),
    ("left upper arm", 9, 10),
    ("left lower arm", 10, 11),
    ("head", 12, 13),
    ("torso", "hip_centre", 12),
)
# VoxelPose's bone groups (indices into SHELF_PCP_LIMBS).
_PCP_GROUPS = (
    ("head", (8,)),
    ("torso", (9,)),
    ("upper arms", (5, 6)),
    ("lower arms", (4, 7)),
    ("upper legs", (1, 2)),
    ("lower legs", (0, 3)),
)


# --- input checks -----------------------------------------------------------------------------


def _points(value, what: str, joints: int | None = None) -> np.ndarray:
    """``value`` as float64 ``[N, J, 3]``; ValueError naming ``what`` otherwise."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0 and arr.ndim < 3:  # [] or [0, 3]: nobody
        arr = arr.reshape(0, joints or 0, 3)
    if arr.ndim != 3 or arr.shape[-1] != 3 or (joints is not None and arr.shape[1] != joints):
        expected = f"[N, {joints if joints is not None else 'J'}, 3]"
        raise ValueError(f"{what}: shape {arr.shape}, expected {expected}")
    return arr


def _gt_frame(value, what: str) -> tuple[list[int], np.ndarray]:
    """(person ids, ``[G, J, 3]``) from an array (ids = rows) or a dict id -> ``[J, 3]``."""
    if isinstance(value, Mapping):
        ids = [int(k) for k in value]
        if not ids:
            return [], np.zeros((0, 0, 3))
        return ids, _points([np.asarray(v, dtype=np.float64) for v in value.values()], what)
    arr = _points(value, what)
    return list(range(len(arr))), arr


def _scores(value, count: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (count,):
        raise ValueError(f"{what}: {arr.size} scores for {count} predictions")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what}: scores must be finite")
    return arr


def _same_length(*named: tuple[str, Sequence]) -> int:
    lengths = {name: len(seq) for name, seq in named if seq is not None}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"frame counts differ: {lengths}")
    return next(iter(lengths.values()))


def _missing_as_nan(poses: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(poses), poses, np.nan)


def _joint_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Euclidean errors ``[..., J]`` (mm); a missing (non-finite) predicted joint is infinitely
    wrong, so it never matches and never scores."""
    dist = np.linalg.norm(_missing_as_nan(pred) - gt, axis=-1)
    return np.where(np.isnan(dist), np.inf, dist)


# --- VoxelPose AP / recall / MPJPE ------------------------------------------------------------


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
        ("predictions", predictions), ("scores", scores), ("ground_truth", ground_truth),
        ("visible", visible),
    )  # fmt: skip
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


# --- Shelf / Campus PCP3D ---------------------------------------------------------------------


@dataclass(frozen=True)
class PCPResult:
    """Shelf / Campus PCP3D (percent) per actor and per limb of :data:`SHELF_PCP_LIMBS`."""

    per_actor: Mapping[int, float]
    per_actor_limb: Mapping[int, tuple[float, ...]]
    frames: Mapping[int, int]
    averaged_actors: tuple[int, ...]
    average: float
    recall_500: float
    limb_names: tuple[str, ...] = field(default=tuple(n for n, _, _ in SHELF_PCP_LIMBS))

    @property
    def per_group(self) -> dict[str, dict[int, float]]:
        """VoxelPose's limb groups (head, torso, upper arms, ...) -> actor -> PCP (%)."""
        limbs = self.per_actor_limb
        return {
            group: {a: float(np.mean([limbs[a][k] for k in ks])) for a in limbs}
            for group, ks in _PCP_GROUPS
        }

    def as_dict(self) -> dict[str, float]:
        out = {f"actor {a}": v for a, v in self.per_actor.items()}
        return out | {"average": self.average, "recall@500": self.recall_500}

    def __str__(self) -> str:
        actors = list(self.per_actor)
        lines = [f"{'PCP3D (%)':<14}" + "".join(f"{'actor ' + str(a):>9}" for a in actors)]
        for group, per_actor in self.per_group.items():
            lines.append(f"{group:<14}" + "".join(f"{per_actor[a]:9.1f}" for a in actors))
        lines.append(f"{'total':<14}" + "".join(f"{self.per_actor[a]:9.1f}" for a in actors))
        lines.append(f"{'frames':<14}" + "".join(f"{self.frames[a]:9d}" for a in actors))
        averaged = ", ".join(map(str, self.averaged_actors))
        lines.append(f"average over actors {averaged}: {self.average:.1f}")
        return "\n".join(lines)


def shelf_pcp3d(
    predictions: Sequence,
    ground_truth: Sequence,
    *,
    average_over: Iterable[int] = (0, 1, 2),
    alpha: float = 0.5,
    recall_threshold: float = RECALL_THRESHOLD_MM,
) -> PCPResult:
    """PCP3D of Shelf-14 poses, as VoxelPose ``lib/dataset/shelf.py::evaluate``.

    For each frame and each actor present, the prediction with the lowest mean joint error
    to that actor (over all 14 joints; one prediction may serve several actors) is scored on
    the 10 limbs of :data:`SHELF_PCP_LIMBS`: a limb is correct when the mean of its two
    end-point errors is at most ``alpha`` times its ground-truth length. PCP per actor =
    correct / scored limbs over all frames; ``average`` is the mean over the actors of
    ``average_over`` that appear.

    A frame without any prediction scores all limbs of each present actor as wrong (VoxelPose
    cannot take such a frame: its ``np.stack`` of no poses raises; a miss is the only reading
    that keeps every present actor in the denominator, as its code does for every frame).

    Args:
        predictions: per frame ``[P, 14, 3]`` mm (Shelf-14 order; map first, e.g. with
            ``mvgnn.skeletons.coco2shelf3D``). A non-finite joint is missing: its error is
            infinite, so the limbs that end there are wrong and the pose's mean error is
            infinite (it is chosen only when no complete pose is there).
        ground_truth: per frame a dict actor id -> ``[14, 3]`` mm, or ``[A, 14, 3]`` with
            the row as actor id and an all-NaN row for an absent actor.
        recall_threshold: ``recall_500`` = share of (frame, actor) whose best prediction's
            mean joint error is below this (mm), as VoxelPose returns beside the PCP.
    """
    frames = _same_length(("predictions", predictions), ("ground_truth", ground_truth))
    correct: dict[int, np.ndarray] = {}
    counted: dict[int, int] = {}
    reached = total = 0
    for f in range(frames):
        ids, gt = _gt_frame(ground_truth[f], f"ground truth, frame {f}")
        if ids:
            gt = _points(gt, f"ground truth, frame {f}", 14)
        pred = _missing_as_nan(_points(predictions[f], f"predictions, frame {f}", 14))
        for actor, pose in zip(ids, gt, strict=True):
            present = np.isfinite(pose).all(-1)
            if not present.any():
                continue
            if not present.all():
                raise ValueError(f"ground truth, frame {f}, actor {actor}: NaN joints")
            hits = np.zeros(len(SHELF_PCP_LIMBS))
            total += 1
            if len(pred):
                err = _joint_errors(pred, pose)  # [P, 14]
                best = int(np.argmin(err.mean(-1)))
                reached += bool(err[best].mean() < recall_threshold)
                hits = _limbs_correct(pred[best], pose, alpha)
            correct[actor] = correct.get(actor, 0) + hits
            counted[actor] = counted.get(actor, 0) + 1
    actors = sorted(counted)
    averaged = tuple(a for a in dict.fromkeys(int(a) for a in average_over) if a in counted)
    if not averaged:
        raise ValueError(f"none of the actors {tuple(average_over)} appears in the ground truth")
    per_limb = {a: tuple(float(v) for v in 100 * correct[a] / counted[a]) for a in actors}
    per_actor = {a: float(np.mean(per_limb[a])) for a in actors}
    return PCPResult(
        per_actor=per_actor,
        per_actor_limb=per_limb,
        frames={a: counted[a] for a in actors},
        averaged_actors=averaged,
        average=float(np.mean([per_actor[a] for a in averaged])),
        recall_500=100 * reached / total,
    )


def _limbs_correct(pred: np.ndarray, gt: np.ndarray, alpha: float) -> np.ndarray:
    """``[10]`` 0/1 per Shelf PCP limb of one pose ``[14, 3]`` against its actor."""

    def point(pose, joint):
        return (pose[2] + pose[3]) / 2 if joint == "hip_centre" else pose[joint]

    hits = np.zeros(len(SHELF_PCP_LIMBS))
    for k, (_, a, b) in enumerate(SHELF_PCP_LIMBS):
        error_a = np.linalg.norm(point(pred, a) - point(gt, a))
        error_b = np.linalg.norm(point(pred, b) - point(gt, b))
        length = np.linalg.norm(point(gt, a) - point(gt, b))
        hits[k] = (error_a + error_b) / 2.0 <= alpha * length
    return hits


# --- matching of people across views (MMG edges) ----------------------------------------------


@dataclass(frozen=True)
class MatchingScores:
    """Counts of same-person pairs; add them over frames. Rates in percent; a rate with an
    empty denominator is 100 (nothing of that kind to get wrong)."""

    true_positives: int
    false_positives: int
    false_negatives: int

    @property
    def precision(self) -> float:
        predicted = self.true_positives + self.false_positives
        return 100.0 * self.true_positives / predicted if predicted else 100.0

    @property
    def recall(self) -> float:
        actual = self.true_positives + self.false_negatives
        return 100.0 * self.true_positives / actual if actual else 100.0

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r else 0.0

    def __add__(self, other: MatchingScores) -> MatchingScores:
        return MatchingScores(
            self.true_positives + other.true_positives,
            self.false_positives + other.false_positives,
            self.false_negatives + other.false_negatives,
        )

    def as_dict(self) -> dict[str, float]:
        return {"precision": self.precision, "recall": self.recall, "F1": self.f1}

    def __str__(self) -> str:
        return (
            f"matching: precision {self.precision:.2f} %, recall {self.recall:.2f} %, "
            f"F1 {self.f1:.2f} % (TP {self.true_positives}, FP {self.false_positives}, "
            f"FN {self.false_negatives})"
        )


def _pair_set(pairs, what: str) -> set[tuple[int, int]]:
    out = set()
    for k, pair in enumerate(pairs):
        i, j = (int(v) for v in pair)
        if i == j:
            raise ValueError(f"{what}: pair {k} joins node {i} to itself")
        out.add((min(i, j), max(i, j)))
    return out


def pairs_from_edge_index(edge_index, keep=None) -> set[tuple[int, int]]:
    """Unordered node pairs ``(i < j)`` of a PyG-style ``edge_index [2, E]``; with ``keep
    [E]`` (bool, e.g. ``probability >= 0.5``) only the kept edges. Both directions of an
    edge give one pair."""
    index = np.asarray(edge_index)
    if index.ndim != 2 or index.shape[0] != 2:
        raise ValueError(f"edge_index: shape {index.shape}, expected [2, E]")
    if keep is not None:
        keep = np.asarray(keep, bool).reshape(-1)
        if keep.shape != (index.shape[1],):
            raise ValueError(f"keep: {keep.size} values for {index.shape[1]} edges")
        index = index[:, keep]
    return _pair_set(index.T, "edge_index")


def same_person_pairs(labels) -> set[tuple[int, int]]:
    """All pairs ``(i < j)`` of nodes with the same cluster label ``labels [N]``; a negative
    label means "no person" and pairs with nothing."""
    labels = np.asarray(labels).reshape(-1)
    out = set()
    for label in np.unique(labels[labels >= 0]):
        members = np.flatnonzero(labels == label)
        out.update((int(a), int(b)) for k, a in enumerate(members) for b in members[k + 1 :])
    return out


def matching_scores(predicted_pairs: Iterable, true_pairs: Iterable) -> MatchingScores:
    """Precision / recall / F1 of predicted same-person pairs against the true ones (pairs
    are unordered ``(i, j)`` node indices)."""
    predicted = _pair_set(predicted_pairs, "predicted pairs")
    actual = _pair_set(true_pairs, "true pairs")
    tp = len(predicted & actual)
    return MatchingScores(tp, len(predicted) - tp, len(actual) - tp)


def matching_scores_from_labels(predicted_labels, true_labels) -> MatchingScores:
    """:func:`matching_scores` of the same-person pairs of two clusterings ``[N]``."""
    predicted, actual = np.asarray(predicted_labels), np.asarray(true_labels)
    if predicted.shape != actual.shape:
        raise ValueError(f"labels: shapes {predicted.shape} and {actual.shape} differ")
    return matching_scores(same_person_pairs(predicted), same_person_pairs(actual))
