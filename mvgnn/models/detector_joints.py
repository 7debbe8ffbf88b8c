"""The joints of a user's 2D detector that canonical15 has no place for (the nose, eyes and
ears, the feet, COCO-WholeBody's face and hands), in 3D.

The chain estimates canonical15 poses; a user who asks for BODY_25 or COCO-17 poses
(``mvgnn-infer output_skeleton=body25``) wants the detector's other joints too, and the
detections have them. For each person found, each view's 2D detection of that person is the
one whose limb joints lie nearest the person's reprojected pose (one detection per person and
view, :func:`scipy.optimize.linear_sum_assignment`, gated by the person's apparent size);
every joint of the detector's skeleton is then triangulated from those detections
(:func:`~mvgnn.geometry.triangulate_robust`: views whose observation disagrees by more than
``threshold_px`` are dropped; fewer than two consistent views give no joint).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import torch

from mvgnn.geometry import Camera, project, triangulate_robust
from mvgnn.skeletons import get_skeleton

__all__ = ["DetectorJoints", "triangulate_detector_joints"]

_LIMBS = tuple(f"{side}_{part}" for side in ("left", "right")
               for part in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle"))  # fmt: skip


class DetectorJoints:
    """The triangulation of a detector's joints for the people found in a frame.

    Args:
        skeleton: the detections' joint set (a 2D skeleton of :mod:`mvgnn.skeletons` with
            the 12 limb joints: coco17, coco18, body25, halpe26, coco_wholebody133).
        min_score: 2D joints scoring below it are not used.
        match: a detection is a person's in a view when the median distance of its limb
            joints to the person's reprojected ones is below this fraction of the person's
            apparent size there (the diagonal of its reprojected limb joints' box).
        threshold_px: a view's observation of a joint is an inlier within this distance of
            the triangulated joint's projection (px).
        reach_mm: a triangulated joint farther than this from every joint of its person's
            pose is not the person's (two views' detections of someone else that agree).
    """

    def __init__(self, skeleton: str, *, min_score: float = 0.05, match: float = 0.15,
                 threshold_px: float = 20.0, reach_mm: float = 300.0):  # fmt: skip
        skel = get_skeleton(skeleton)
        missing = [j for j in _LIMBS if j not in skel.joints]
        if missing:
            raise ValueError(
                f"DetectorJoints: skeleton {skel.name!r} lacks the limb joints {missing}"
            )
        if not (0 <= min_score <= 1 and match > 0 and threshold_px > 0 and reach_mm > 0):
            raise ValueError(
                f"DetectorJoints: min_score {min_score} (in [0, 1]), match {match}, "
                f"threshold_px {threshold_px} and reach_mm {reach_mm} (> 0)"
            )
        self.skeleton = skel
        self.min_score, self.match, self.threshold_px = float(min_score), match, threshold_px
        self.reach_mm = float(reach_mm)
        self._limbs = list(skel.indices(_LIMBS))
        self._canonical = list(get_skeleton("canonical15").indices(_LIMBS))

    def __call__(
        self, poses: np.ndarray, cameras: Camera, people: Sequence[np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """The detector's joints of the people found.

        Args:
            poses: ``[P, 15, 3]`` canonical15 poses (mm, world) of the people found.
            cameras: the frame's cameras ``[V]``.
            people: per view, the detections ``[D_v, J, 3]`` (x px, y px, score); a joint
                outside its image is not used.

        Returns:
            ``joints [P, J, 3]`` (mm, NaN where fewer than two views agree) and
            ``confidence [P, J]`` (the mean score of the views used, 0 where none).
        """
        num_people, num_joints = len(poses), self.skeleton.num_joints
        if num_people == 0 or len(people) < 2:
            return np.full((num_people, num_joints, 3), np.nan), np.zeros((num_people, num_joints))
        dtype = torch.float64
        pixels = np.full((num_people, len(people), num_joints, 2), np.nan)
        weights = np.zeros((num_people, len(people), num_joints))
        limbs = torch.as_tensor(np.asarray(poses)[:, self._canonical], dtype=dtype)  # [P, 12, 3]
        projected, depth = project(limbs, cameras.to(dtype)[:, None], return_depth=True)
        sizes = cameras.image_size.cpu().double().numpy()  # [V, 2] (width, height) px
        for v, detections in enumerate(people):
            detections = np.array(detections, dtype=np.float64).reshape(-1, num_joints, 3)
            x, y = detections[..., 0], detections[..., 1]
            outside = (x < 0) | (y < 0) | (x >= sizes[v, 0]) | (y >= sizes[v, 1])
            detections[outside, 2] = 0.0  # a detector's or a calibration's error
            for p, d in self._assign(projected[v].numpy(), depth[v].numpy(), detections):
                seen = detections[d, :, 2] >= max(self.min_score, np.nextafter(0.0, 1.0))
                pixels[p, v, seen] = detections[d, seen, :2]
                weights[p, v, seen] = detections[d, seen, 2]
        found = triangulate_robust(
            torch.as_tensor(pixels, dtype=dtype), cameras.to(dtype)[None],
            torch.as_tensor(weights, dtype=dtype), torch.as_tensor(weights > 0),
            threshold=self.threshold_px,
        )  # fmt: skip
        joints = found.points.numpy()  # [P, J, 3]
        used = found.inliers.numpy()  # [P, V, J]
        count = used.sum(1)
        confidence = np.where(count > 0, (weights * used).sum(1) / np.maximum(count, 1), 0.0)
        body = np.asarray(poses, dtype=np.float64)  # [P, 15, 3]
        distance = np.linalg.norm(joints[:, :, None] - body[:, None], axis=-1)  # [P, J, 15]
        distance = np.where(np.isnan(distance), np.inf, distance)  # a joint not found: far
        nearest = distance.min(-1)
        valid = found.valid.numpy() & (nearest <= self.reach_mm)
        joints[~valid] = np.nan
        return joints, np.where(valid, confidence, 0.0)

    def _assign(self, projected: np.ndarray, depth: np.ndarray, detections: np.ndarray):
        """(person, detection) pairs of one view: ``projected [P, 12, 2]`` px and ``depth
        [P, 12]`` mm of the people's limb joints, ``detections [D, J, 3]``."""
        from scipy.optimize import linear_sum_assignment

        if len(detections) == 0:
            return []
        limbs = detections[:, self._limbs]  # [D, 12, 3]
        seen = limbs[..., 2] >= max(self.min_score, np.nextafter(0.0, 1.0))
        in_front = depth > 0  # [P, 12]
        distance = np.linalg.norm(projected[:, None] - limbs[None, ..., :2], axis=-1)
        usable = seen[None] & in_front[:, None]  # [P, D, 12]
        distance = np.where(usable, distance, np.nan)
        enough = usable.sum(-1) >= 3
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # no joint in common: NaN
            median = np.nanmedian(np.where(enough[..., None], distance, np.nan), axis=-1)
        span = np.where(in_front[..., None], projected, np.nan)
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a person behind the camera
            size = np.linalg.norm(np.nanmax(span, 1) - np.nanmin(span, 1), axis=-1)  # [P]
        cost = median / size[:, None]
        gate = np.isfinite(cost) & (cost < self.match)
        if not gate.any():
            return []
        rows, cols = linear_sum_assignment(np.where(gate, cost, 1e6))
        return [(int(p), int(d)) for p, d in zip(rows, cols, strict=True) if gate[p, d]]


def triangulate_detector_joints(
    skeleton: str, poses: np.ndarray, cameras: Camera, people: Sequence[np.ndarray], **options
) -> tuple[np.ndarray, np.ndarray]:
    """:class:`DetectorJoints` ``(skeleton, **options)`` of one frame."""
    return DetectorJoints(skeleton, **options)(poses, cameras, people)
