"""Initial 3D poses of localised people (the first stage of paper section 3.4).

:class:`TriangulationPoseEstimator` is the learning-free estimator: for each person centre
and each joint, the candidates of that joint near the person in each view are triangulated
robustly. Every (pair of views, candidate in each) is a hypothesis; the one whose point
reprojects within ``threshold_px`` of a candidate in the most views (each weighted by the
candidate's score and by ``1 - distance / threshold_px``), within ``reach_mm`` of the centre,
wins, and is refitted by a score-weighted DLT on those inlier candidates. People claim joints
greedily, best hypothesis first (ties go to the person whose centre is nearer), and a
candidate goes to one person only. All hypotheses of a frame are scored in one batched
computation.

The volumetric regressor and the heatmap-fusion estimator of issue 6 join this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from mvgnn.data.frame import Frame, ranks_in_groups
from mvgnn.geometry import project, triangulate
from mvgnn.skeletons import get_skeleton

__all__ = ["InitialPoses", "TriangulationPoseEstimator"]


@dataclass
class InitialPoses:
    """``poses [P, J, 3]`` (mm; NaN where a joint was not found) and ``confidence [P, J]`` in
    [0, 1] (the inlier candidates' summed scores over the number of views)."""

    poses: Tensor
    confidence: Tensor


def _candidate_table(frame: Frame, num_joints: int) -> tuple[Tensor, Tensor]:
    """Padded candidates ``[V, J, K, 3]`` (x, y, score) and their validity ``[V, J, K]``."""
    ev = frame.evidence
    group = ev.keypoint_view * num_joints + ev.keypoint_joint
    slots = ev.num_views * num_joints
    rank, counts = ranks_in_groups(group, slots)
    kmax = max(int(counts.max()) if group.numel() else 0, 1)
    table = ev.keypoints.new_zeros(slots, kmax, 3)
    valid = torch.zeros(slots, kmax, dtype=torch.bool)
    table[group, rank] = ev.keypoints
    valid[group, rank] = True
    return table.view(ev.num_views, num_joints, kmax, 3), valid.view(ev.num_views, num_joints, kmax)


class TriangulationPoseEstimator:
    """Learning-free initial poses from the 2D keypoint candidates of a frame.

    Args:
        radius_mm: a candidate belongs to a person in a view when it lies within this
            distance of the person's centre, projected at the centre's depth
            (``f * radius / depth`` px).
        threshold_px: a view is an inlier of a hypothesis when a candidate of the joint lies
            this close to the hypothesis' projection.
        reach_mm: a joint lies at most this far from its person's centre.
        refinements: refits on the candidates nearest the previous fit.
    """

    def __init__(
        self,
        radius_mm: float = 1100.0,
        threshold_px: float = 20.0,
        reach_mm: float = 1200.0,
        refinements: int = 1,
    ):
        if not (radius_mm > 0 and threshold_px > 0 and reach_mm > 0):
            raise ValueError(
                f"TriangulationPoseEstimator: radius_mm {radius_mm}, threshold_px "
                f"{threshold_px} and reach_mm {reach_mm} must be positive"
            )
        self.radius_mm = float(radius_mm)
        self.threshold_px = float(threshold_px)
        self.reach_mm = float(reach_mm)
        self.refinements = int(refinements)

    @staticmethod
    def _assign(rank, person, joint, inlier, best_k, num_people, num_joints):
        """Greedy, best rank first: each (person, joint) takes its best hypothesis that still
        has two inlier views whose candidates no other person took (a detected joint is one
        person's; the taken views are dropped from its inliers), so two people close together
        do not both claim the same joint. Returns the hypothesis of each (person, joint)
        ``[P J]`` (``-1`` where none) and the inliers left to each hypothesis ``[H, V]``."""
        winner = torch.full((num_people * num_joints,), -1, dtype=torch.long)
        kept = inlier.clone()
        order = torch.argsort(rank, descending=True)
        order = order[rank[order] > 0].tolist()
        slot = (person * num_joints + joint).tolist()
        views = [torch.nonzero(row).flatten().tolist() for row in inlier]
        cand = best_k.tolist()
        taken: set[tuple[int, int, int]] = set()
        left = num_people * num_joints
        for h in order:
            if winner[slot[h]] >= 0:
                continue
            j = slot[h] % num_joints
            free = [v for v in views[h] if (v, j, cand[h][v]) not in taken]
            if len(free) < 2:
                continue
            winner[slot[h]] = h
            kept[h] = False
            kept[h, free] = True
            taken.update((v, j, cand[h][v]) for v in free)
            left -= 1
            if left == 0:
                break
        return winner, kept

    def _support(self, points, person, joint, table, near, cams):
        """For points ``[H, 3]`` of (person, joint) ``[H]``: per view the nearest of the
        person's candidates of that joint ``best_k [H, V]``, whether it is an inlier
        (within ``threshold_px``, point in front), its score and its agreement
        ``1 - distance / threshold_px`` (0 for outliers)."""
        reprojected, depth = project(points[:, None, None, :], cams, return_depth=True)
        reprojected, depth = reprojected[:, :, 0], depth[:, :, 0]  # [H, V, 2], [H, V]
        cands = table[:, joint].transpose(0, 1)  # [H, V, K, 3]
        dist = (cands[..., :2] - reprojected[:, :, None, :]).norm(dim=-1)
        dist = torch.where(near[person, :, joint], dist, torch.full_like(dist, float("inf")))
        best_dist, best_k = dist.min(dim=-1)
        inlier = (best_dist < self.threshold_px) & (depth > 0)
        # Soft inliers: a view counts by its candidate's score times how well it agrees, so
        # that of two hypotheses seen by the same views the geometrically consistent one wins
        # (a wrong pairing of two views leaves a residual in both).
        agreement = (1 - best_dist / self.threshold_px).clamp_min(0) * inlier
        cand_score = cands[..., 2].gather(-1, best_k[..., None])[..., 0]
        return best_k, inlier, cand_score, agreement

    @torch.inference_mode()
    def __call__(self, frame: Frame, centres: Tensor) -> InitialPoses:
        """Initial poses ``[P, J, 3]`` of the people at ``centres [P, 3]`` (mm) in the frame's
        evidence joint set (``frame.evidence.joints``)."""
        cams = frame.cameras
        dtype = cams.dtype
        num_joints = get_skeleton(frame.evidence.joints).num_joints
        num_views = frame.num_views
        centres = torch.as_tensor(centres, dtype=dtype).reshape(-1, 3)
        num_people = centres.shape[0]
        nan = torch.full((num_people, num_joints, 3), float("nan"), dtype=dtype)
        if num_people == 0 or num_views < 2 or frame.evidence.keypoints.shape[0] == 0:
            return InitialPoses(nan, torch.zeros(num_people, num_joints, dtype=dtype))
        table, valid = _candidate_table(frame, num_joints)  # [V, J, K, 3], [V, J, K]
        table = table.to(dtype)
        kmax = table.shape[2]

        # Which candidates may belong to each person: near its projected centre.
        centre_px, depth = project(centres, cams, return_depth=True)  # [V, P, 2], [V, P]
        radius_px = cams.K[:, 0, 0, None] * self.radius_mm / depth.clamp_min(1.0)  # [V, P]
        offset = table[None, :, :, :, :2] - centre_px.transpose(0, 1)[:, :, None, None, :]
        near = offset.norm(dim=-1) < radius_px.T[:, :, None, None]  # [P, V, J, K]
        near &= valid[None] & (depth.T > 0)[:, :, None, None]

        # Hypotheses: person p, joint j, views va < vb, candidates ka, kb.
        va, vb = torch.triu_indices(num_views, num_views, offset=1)  # [M]
        ka, kb = torch.meshgrid(torch.arange(kmax), torch.arange(kmax), indexing="ij")
        ka, kb = ka.reshape(-1), kb.reshape(-1)
        p, j, m, k = torch.meshgrid(
            torch.arange(num_people), torch.arange(num_joints), torch.arange(va.numel()),
            torch.arange(ka.numel()), indexing="ij",
        )  # fmt: skip
        p, j, m, k = p.reshape(-1), j.reshape(-1), m.reshape(-1), k.reshape(-1)
        view_a, view_b, cand_a, cand_b = va[m], vb[m], ka[k], kb[k]
        usable = near[p, view_a, j, cand_a] & near[p, view_b, j, cand_b]
        p, j, view_a, view_b = p[usable], j[usable], view_a[usable], view_b[usable]
        cand_a, cand_b = cand_a[usable], cand_b[usable]
        if p.numel() == 0:
            return InitialPoses(nan, torch.zeros(num_people, num_joints, dtype=dtype))
        pixels = torch.stack([table[view_a, j, cand_a, :2], table[view_b, j, cand_b, :2]], 1)
        pair_cams = cams[torch.stack([view_a, view_b], 1)]  # [H, 2]
        points = triangulate(pixels[:, :, None, :], pair_cams).points[:, 0]  # [H, 3]

        # Score each hypothesis by the views that see one of the person's candidates near it.
        best_k, inlier, cand_score, agreement = self._support(points, p, j, table, near, cams)
        score = (cand_score * agreement).sum(-1)
        reach = (points - centres[p]).norm(dim=-1)
        ok = torch.isfinite(points).all(-1) & (reach < self.reach_mm)
        score = torch.where(ok, score, torch.zeros_like(score))
        # Between people: of equally supported hypotheses, a joint nearer the person's centre
        # is more likely its own (at most a quarter of one view's support).
        rank = score - 0.25 * (reach / self.reach_mm) * (score > 0)

        winner, inlier = self._assign(rank, p, j, inlier, best_k, num_people, num_joints)

        # Refit each winner on its inlier candidates (a score-weighted DLT over all views),
        # then once more on the candidates nearest the refitted point.
        found = winner >= 0
        slots = torch.nonzero(found).flatten()
        h = winner[found]
        weight = torch.zeros(num_views, num_people * num_joints, dtype=dtype)
        poses = nan.view(-1, 3).clone()
        for _ in range(1 + self.refinements):
            chosen = (
                table[:, j[h]]
                .transpose(0, 1)
                .gather(2, best_k[h][..., None, None].expand(-1, -1, 1, 3))[:, :, 0]
            )  # [n, V, 3]
            obs = torch.zeros(num_views, slots.numel(), 2, dtype=dtype)
            obs[:] = chosen[..., :2].transpose(0, 1)
            w = (chosen[..., 2] * inlier[h]).transpose(0, 1)
            refit = triangulate(obs, cams, weights=w, mask=w > 0)
            good = refit.valid & torch.isfinite(refit.points).all(-1)
            poses[slots] = torch.where(good[:, None], refit.points, float("nan"))
            weight[:, slots] = w * good
            # The candidates nearest each refitted point become its inliers.
            point = torch.where(good[:, None], refit.points, points[h])
            best_k[h], inlier[h], _, _ = self._support(point, p[h], j[h], table, near, cams)
        confidence = torch.where(found, weight.sum(0) / num_views, torch.zeros(()))
        return InitialPoses(
            poses.view(num_people, num_joints, 3),
            confidence.clamp(0, 1).view(num_people, num_joints),
        )
