"""Shelf / Campus PCP3D as VoxelPose's ``lib/dataset/shelf.py::evaluate``
(:func:`shelf_pcp3d`, :class:`PCPResult`), on the 10 limbs of :data:`SHELF_PCP_LIMBS`."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from mvgnn.metrics._inputs import _gt_frame, _joint_errors, _missing_as_nan, _points, _same_length
from mvgnn.metrics.voxelpose import RECALL_THRESHOLD_MM

__all__ = ["SHELF_PCP_LIMBS", "PCPResult", "shelf_pcp3d"]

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
