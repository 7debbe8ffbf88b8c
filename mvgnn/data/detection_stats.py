"""Statistics of 2D detections against projected ground truth: how far the nearest candidate
of each joint type lies, how often a joint is missed, how many false candidates a view has,
their scores. Measured the same way on real and on synthetic evidence, so the detection
noise model (:mod:`mvgnn.data.noise`) can be fitted and checked like for like
(``experiments/fit_noise_model.py``)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import torch
from torch import Tensor

from mvgnn.data.frame import Evidence2D
from mvgnn.data.noise.model import (
    _MIN_DEPTH_MM,
    _SKELETON,
    JOINTS,
    NUM_JOINTS,
    DetectionNoiseModel,
)
from mvgnn.data.noise.occlusion import _image_mask, _project_np, occlusion_mask
from mvgnn.geometry import Camera

__all__ = [
    "DEPTH_BINS_MM",
    "HIGH_SCORE",
    "DetectionStatistics",
    "detection_statistics",
    "triangulation_statistics",
]

# --- statistics ---------------------------------------------------------------------------

#: Depth bins (mm) of the error-against-depth table.
DEPTH_BINS_MM = (0.0, 3500.0, 4500.0, math.inf)
#: Scores at or above this split false candidates into confident and weak ones.
HIGH_SCORE = 0.5


@dataclass
class DetectionStatistics:
    """Raw measurements of 2D evidence against projected ground truth.

    One record per ground-truth joint projected inside a view's image: ``error`` (px, the
    distance to the nearest candidate of its joint type, ``inf`` if none), ``nearest_score``
    (that candidate's score, NaN if none), ``depth`` (mm), ``occluded`` (by
    :func:`occlusion_mask`), ``joint`` and ``instance`` (one id per frame, view and person).
    One record per candidate: ``score``, ``is_true`` (within ``match_px`` of a projected
    ground-truth joint of its type), ``near_any`` (px, to the nearest projected ground-truth
    joint of any type in its view) and ``cand_joint``.
    ``outside`` counts ground-truth joints projected outside the image (in front of the
    camera), ``outside_detected`` those with a candidate of their type within ``match_px``;
    ``view_frames`` the (frame, view) pairs measured.
    """

    match_px: float
    error: np.ndarray
    instance: np.ndarray
    nearest_score: np.ndarray
    depth: np.ndarray
    occluded: np.ndarray
    joint: np.ndarray
    score: np.ndarray
    is_true: np.ndarray
    near_any: np.ndarray
    cand_joint: np.ndarray
    outside: int
    outside_detected: int
    view_frames: int

    def summary(self) -> dict:
        """The figures compared between real and synthetic evidence.

        Per-joint entries are arrays ``[16]``: the 15 canonical joints, then all pooled.
        ``median_px`` / ``q25_px`` / ``q75_px`` / ``q90_px``: nearest-candidate error of the
        detected joints (error < ``match_px``); ``miss``: share of joints with no candidate
        within ``match_px`` (``miss_unoccluded``, ``miss_occluded``: among those (not)
        occluded; ``occluded``: their share); ``false_per_view``: false candidates per view
        and frame (``false_high_per_view`` / ``false_low_per_view``: with score >= / <
        :data:`HIGH_SCORE`); ``false_share``: false / all candidates; ``true_score`` /
        ``false_score``: mean scores. Pooled only: ``false_near_share`` (false candidates
        within ``2 match_px`` of some ground-truth joint of any type), ``person_miss`` (share of
        the people seen with at least 5 joints in a view who have 80 % of them missed),
        ``median_px_by_depth`` over :data:`DEPTH_BINS_MM`, ``depth_slope`` (least-squares
        slope of log error against log depth, per-joint intercepts), ``median_px_occluded``
        / ``_unoccluded`` and ``score_occluded`` / ``_unoccluded`` (mean score of the nearest
        candidate of a detected joint), ``outside_share`` (of the projected joints, those
        outside the image) and ``outside_detected``.
        """
        matched = self.error < self.match_px
        false = ~self.is_true
        high = self.score >= HIGH_SCORE

        def per_joint(fn, joint, mask):
            return np.array([*(fn(mask & (joint == j)) for j in range(NUM_JOINTS)), fn(mask)])

        def error_quantile(q):
            return lambda m: float(np.quantile(self.error[m], q)) if m.any() else math.nan

        def share(numerator):
            return lambda m: float((numerator & m).sum() / m.sum()) if m.any() else math.nan

        def per_view(m):
            return float(m.sum()) / max(self.view_frames, 1)

        def mean_of(values):
            return lambda m: float(values[m].mean()) if m.any() else math.nan

        every = np.ones_like(matched)
        out: dict = {"joints": [*_SKELETON.joints, "all"], "view_frames": self.view_frames}
        out["n"] = per_joint(lambda m: float(m.sum()), self.joint, every)
        for name, q in (("median_px", 0.5), ("q25_px", 0.25), ("q75_px", 0.75), ("q90_px", 0.9)):
            out[name] = per_joint(error_quantile(q), self.joint, matched)
        out["miss"] = per_joint(share(~matched), self.joint, every)
        out["miss_unoccluded"] = per_joint(share(~matched), self.joint, ~self.occluded)
        out["miss_occluded"] = per_joint(share(~matched), self.joint, self.occluded)
        out["occluded"] = per_joint(share(self.occluded), self.joint, every)
        out["person_miss"] = self._person_miss(matched)
        out["false_per_view"] = per_joint(per_view, self.cand_joint, false)
        out["false_high_per_view"] = per_joint(per_view, self.cand_joint, false & high)
        out["false_low_per_view"] = per_joint(per_view, self.cand_joint, false & ~high)
        out["false_share"] = per_joint(share(false), self.cand_joint, np.ones_like(false))
        out["true_score"] = per_joint(mean_of(self.score), self.cand_joint, self.is_true)
        out["false_score"] = per_joint(mean_of(self.score), self.cand_joint, false)

        near = self.near_any < 2 * self.match_px
        out["false_near_share"] = share(near)(false)
        edges = DEPTH_BINS_MM
        out["depth_bins_mm"] = list(edges)
        in_bin = [matched & (self.depth >= lo) & (self.depth < hi) for lo, hi in pairwise(edges)]
        out["median_px_by_depth"] = np.array([error_quantile(0.5)(m) for m in in_bin])
        out["n_by_depth"] = np.array([float(m.sum()) for m in in_bin])
        out["depth_slope"] = self._depth_slope(matched)
        out["median_px_occluded"] = error_quantile(0.5)(matched & self.occluded)
        out["median_px_unoccluded"] = error_quantile(0.5)(matched & ~self.occluded)
        out["score_occluded"] = mean_of(self.nearest_score)(matched & self.occluded)
        out["score_unoccluded"] = mean_of(self.nearest_score)(matched & ~self.occluded)
        out["outside_share"] = self.outside / max(self.outside + len(self.error), 1)
        out["outside_detected"] = self.outside_detected / self.outside if self.outside else math.nan
        return out

    def _person_miss(self, matched: np.ndarray) -> float:
        """Share of the people seen with >= 5 joints in a view who have >= 80 % of them missed."""
        if not len(self.instance):
            return math.nan
        seen = np.bincount(self.instance)
        missed = np.bincount(self.instance, ~matched, minlength=len(seen))
        counted = seen >= 5
        if not counted.any():
            return math.nan
        return float((missed[counted] >= 0.8 * seen[counted]).mean())

    def _depth_slope(self, matched: np.ndarray) -> float:
        """Slope of ``log error ~ a_joint + b log depth`` over the detected joints."""
        keep = matched & (self.error > 0)
        if keep.sum() < 2 * NUM_JOINTS:
            return math.nan
        log_e, log_d, joint = np.log(self.error[keep]), np.log(self.depth[keep]), self.joint[keep]
        # Removing each joint's mean is the least-squares fit with per-joint intercepts.
        counts = np.maximum(np.bincount(joint, minlength=NUM_JOINTS), 1)
        log_e = log_e - (np.bincount(joint, log_e, NUM_JOINTS) / counts)[joint]
        log_d = log_d - (np.bincount(joint, log_d, NUM_JOINTS) / counts)[joint]
        denominator = float((log_d * log_d).sum())
        return float((log_d * log_e).sum() / denominator) if denominator > 0 else math.nan


def detection_statistics(
    samples: Iterable[tuple[Evidence2D, Tensor | np.ndarray, Camera]],
    *,
    match_px: float = 50.0,
    occlusion_model: DetectionNoiseModel | None = None,
) -> DetectionStatistics:
    """Measure 2D evidence against the ground truth it should show.

    Args:
        samples: ``(evidence, poses [P, 15, 3] canonical15 mm, cameras [V])`` per frame.
        match_px: a ground-truth joint is detected when a candidate of its type lies within
            this distance (px); a candidate farther than this from every projected
            ground-truth joint of its type is false.
        occlusion_model: supplies the occlusion geometry of the ``occluded`` flag (generic
            defaults if None); use the same one for evidence that is to be compared.
    """
    per_gt = ("error", "instance", "nearest_score", "depth", "occluded", "joint")
    per_candidate = ("score", "is_true", "near_any", "cand_joint")
    cols: dict[str, list] = {k: [] for k in (*per_gt, *per_candidate)}
    outside = outside_detected = view_frames = instances = 0
    for evidence, poses, cameras in samples:
        if evidence.joints != JOINTS:
            raise ValueError(
                f"detection_statistics: evidence in {evidence.joints!r}, expected {JOINTS!r}"
            )
        poses = torch.as_tensor(poses)
        V, P, J = evidence.num_views, int(poses.shape[0]), NUM_JOINTS
        view_frames += V
        kp = evidence.keypoints.detach().cpu().double().numpy()
        kview = evidence.keypoint_view.cpu().numpy()
        kjoint = evidence.keypoint_joint.cpu().numpy()
        sizes = cameras.image_size.cpu().double().numpy()
        focal = ((cameras.K[:, 0, 0] + cameras.K[:, 1, 1]) / 2).cpu().double().numpy()
        if P:
            pixels, depth = _project_np(poses.to(cameras.dtype).reshape(-1, 3), cameras)
            pixels, depth = pixels.reshape(V, P, J, 2), depth.reshape(V, P, J)
        else:
            pixels, depth = np.zeros((V, 0, J, 2)), np.zeros((V, 0, J))
        front = depth > _MIN_DEPTH_MM
        inside = front & _image_mask(pixels, sizes, 0.0)

        # [K, P, J]: every candidate to every projected joint of its own view.
        diff = kp[:, None, None, :2] - pixels[kview]
        dist_all = np.where(front[kview], np.linalg.norm(diff, axis=-1), np.inf)
        dist = dist_all[np.arange(len(kjoint)), :, kjoint]  # [K, P]: its own joint type
        cell = kview * J + kjoint
        nearest = np.full((V * J, P), np.inf)
        np.minimum.at(nearest, cell, dist)
        # The score of the nearest candidate: the candidate attaining the minimum.
        attains = (dist == nearest[cell]) & np.isfinite(dist)  # [K, P]
        nearest_score = np.full((V * J, P), np.nan)
        k_idx, p_idx = np.nonzero(attains)
        nearest_score[cell[k_idx], p_idx] = kp[k_idx, 2]
        nearest = nearest.reshape(V, J, P).transpose(0, 2, 1)  # [V, P, J]
        nearest_score = nearest_score.reshape(V, J, P).transpose(0, 2, 1)

        occluded = occlusion_mask(pixels, depth, focal, occlusion_model)
        cols["error"].append(nearest[inside])
        ids = instances + np.arange(V * P).reshape(V, P, 1)
        cols["instance"].append(np.broadcast_to(ids, inside.shape)[inside])
        instances += V * P
        cols["nearest_score"].append(nearest_score[inside])
        cols["depth"].append(depth[inside])
        cols["occluded"].append(occluded[inside])
        cols["joint"].append(np.broadcast_to(np.arange(J), inside.shape)[inside])
        lost = front & ~inside
        outside += int(lost.sum())
        outside_detected += int((lost & (nearest < match_px)).sum())
        cols["score"].append(kp[:, 2])
        cols["is_true"].append(dist.min(axis=1, initial=np.inf) < match_px)
        cols["near_any"].append(dist_all.reshape(len(kjoint), -1).min(axis=1, initial=np.inf))
        cols["cand_joint"].append(kjoint)
    dtypes = {"occluded": bool, "is_true": bool, "joint": np.int64, "cand_joint": np.int64}
    dtypes["instance"] = np.int64
    arrays = {
        k: np.concatenate(v) if v else np.zeros(0, dtype=dtypes.get(k, np.float64))
        for k, v in cols.items()
    }
    return DetectionStatistics(
        match_px=match_px,
        outside=outside,
        outside_detected=outside_detected,
        view_frames=view_frames,
        **arrays,
    )


# --- agreement between the views -------------------------------------------------------------


def triangulation_statistics(
    samples: Iterable[tuple[Evidence2D, Tensor | np.ndarray, Camera]],
    *,
    match_px: float = 50.0,
    min_views: int = 3,
) -> dict[str, np.ndarray]:
    """How far the views agree on each joint: every ground-truth joint triangulated (DLT on
    undistorted pixels) from its nearest candidate in each view where one lies within
    ``match_px``, when at least ``min_views`` views have one.

    The per-view statistics of :func:`detection_statistics` cannot tell an error the views
    share (a 3D offset: small residuals, triangulated off the truth) from one they do not
    (independent per-view errors: large residuals, averaged by triangulation); matching and
    triangulation treat the two very differently.

    Returns:
        ``error_3d_mm`` and ``residual_px``: ``[16]`` medians (the 15 canonical joints, then
        all pooled) of the triangulated joint's distance to the ground truth (mm) and of its
        per-joint median reprojection distance to the candidates it was made from (px);
        ``n`` ``[16]`` the joints triangulated.
    """
    from mvgnn.geometry import undistort_points

    errors, residuals, joints = [], [], []
    for evidence, poses, cameras in samples:
        poses = torch.as_tensor(poses)
        V, P, J = evidence.num_views, int(poses.shape[0]), NUM_JOINTS
        if not P or not len(evidence.keypoint_view):
            continue
        kp = evidence.keypoints.detach().cpu().double().numpy()[:, :2]
        kview = evidence.keypoint_view.cpu().numpy()
        kjoint = evidence.keypoint_joint.cpu().numpy()
        pixels, depth = _project_np(poses.to(cameras.dtype).reshape(-1, 3), cameras)
        pixels, depth = pixels.reshape(V, P, J, 2), depth.reshape(V, P, J)
        undistorted = np.zeros_like(kp)
        for v in range(V):
            mine = kview == v
            if mine.any():
                undistorted[mine] = (
                    undistort_points(
                        torch.from_numpy(kp[mine]).to(cameras.dtype), cameras[v], return_pixels=True
                    )
                    .double()
                    .numpy()
                )
        # Nearest candidate of each (view, person, joint) among its own view and type.
        dist = np.linalg.norm(kp[:, None, :] - pixels[kview, :, kjoint], axis=-1)  # [K, P]
        dist[~(depth[kview, :, kjoint] > _MIN_DEPTH_MM)] = np.inf
        cell = kview * J + kjoint
        best = np.full((V * J, P), np.inf)
        np.minimum.at(best, cell, dist)
        pick = np.full((V * J, P), -1)
        k_idx, p_idx = np.nonzero((dist == best[cell]) & (dist < match_px))
        pick[cell[k_idx], p_idx] = k_idx
        pick = pick.reshape(V, J, P)
        projection = cameras.projection_matrix.detach().cpu().double().numpy()  # [V, 3, 4]
        for p in range(P):
            for j in range(J):
                views = np.nonzero(pick[:, j, p] >= 0)[0]
                if len(views) < min_views:
                    continue
                k = pick[views, j, p]
                x, y = undistorted[k, 0:1], undistorted[k, 1:2]
                Pm = projection[views]
                rows = np.concatenate([x * Pm[:, 2] - Pm[:, 0], y * Pm[:, 2] - Pm[:, 1]])
                point = np.linalg.svd(rows)[2][-1]
                if abs(point[3]) < 1e-12:
                    continue
                point = point[:3] / point[3]
                back, _ = _project_np(
                    torch.from_numpy(point[None]).to(cameras.dtype),
                    cameras[torch.from_numpy(views)],
                )
                errors.append(float(np.linalg.norm(point - poses[p, j].double().numpy())))
                residuals.append(float(np.median(np.linalg.norm(back[:, 0] - kp[k], axis=-1))))
                joints.append(j)
    errors_a, residuals_a, joints_a = np.array(errors), np.array(residuals), np.array(joints)

    def per_joint(values):
        return np.array(
            [
                *(
                    float(np.median(values[joints_a == j])) if (joints_a == j).any() else math.nan
                    for j in range(NUM_JOINTS)
                ),
                float(np.median(values)) if len(values) else math.nan,
            ]
        )

    counts = np.array([*(float((joints_a == j).sum()) for j in range(NUM_JOINTS)), len(joints_a)])
    return {"error_3d_mm": per_joint(errors_a), "residual_px": per_joint(residuals_a), "n": counts}
