"""The learning-free estimator, :class:`TriangulationPoseEstimator` (see
:mod:`mvgnn.models.initial_pose`), and its candidate tables and pair-of-views hypotheses.
"""

from __future__ import annotations

import torch
from torch import Tensor

from mvgnn.data.frame import Frame, ranks_in_groups
from mvgnn.geometry import project, triangulate_midpoint
from mvgnn.models.initial_pose.people import (
    _assign_people,
    _centre_clusters,
    _People,
    _people_table,
    _rays,
    _single_view_rays,
    _triangulate,
)
from mvgnn.models.initial_pose.records import InitialPoses
from mvgnn.skeletons import get_skeleton


def _candidate_table(frame: Frame, num_joints: int) -> tuple[Tensor, Tensor, Tensor]:
    """Padded candidates ``[V, J, K, 3]`` (x, y, score), their validity ``[V, J, K]`` and
    their row in the evidence's keypoint table ``[V, J, K]`` (``-1`` padding)."""
    ev = frame.evidence
    group = ev.keypoint_view * num_joints + ev.keypoint_joint
    slots = ev.num_views * num_joints
    rank, counts = ranks_in_groups(group, slots)
    kmax = max(int(counts.max()) if group.numel() else 0, 1)
    table = ev.keypoints.new_zeros(slots, kmax, 3)
    row = torch.full((slots, kmax), -1, dtype=torch.long)
    table[group, rank] = ev.keypoints
    row[group, rank] = torch.arange(group.numel())
    shape = (ev.num_views, num_joints, kmax)
    return table.view(*shape, 3), (row >= 0).view(shape), row.view(shape)


def _pair_hypotheses(near: Tensor, needed: Tensor | None = None) -> tuple[Tensor, ...]:
    """Every (person p, joint j, views va < vb, candidates ka, kb) with both candidates near
    the person (``near [P, V, J, K]``; only the (p, j) of ``needed [P, J]`` where given):
    six ``[H]`` long tensors, in the order of the dense enumeration (p, j, view pair, ka,
    kb), built from the near candidates alone (a crowd's dense product has millions of
    entries, its near pairs thousands)."""
    num_people, num_views, num_joints, kmax = near.shape
    if needed is not None:
        near = near & needed[:, None, :, None]
    p, v, j, k = torch.nonzero(near, as_tuple=True)  # sorted by (p, v, j, k)
    group = p * num_joints + j
    order = torch.argsort(group, stable=True)  # by (p, j), then v, k
    p, v, j, k, group = p[order], v[order], j[order], k[order], group[order]
    counts = torch.bincount(group, minlength=num_people * num_joints)
    starts = torch.cumsum(counts, 0) - counts
    partners = counts[group]  # each entry pairs with every entry of its (p, j)
    left = torch.repeat_interleave(torch.arange(group.numel()), partners)
    run_start = torch.repeat_interleave(torch.cumsum(partners, 0) - partners, partners)
    right = starts[group[left]] + torch.arange(left.numel()) - run_start
    keep = v[left] < v[right]
    left, right = left[keep], right[keep]
    pair = torch.full((num_views, num_views), -1, dtype=torch.long)
    va, vb = torch.triu_indices(num_views, num_views, offset=1)
    pair[va, vb] = torch.arange(va.numel())
    m = pair[v[left], v[right]]
    dense = ((group[left] * va.numel() + m) * kmax + k[left]) * kmax + k[right]
    order = torch.argsort(dense)
    left, right = left[order], right[order]
    return p[left], j[left], v[left], v[right], k[left], k[right]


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
        use_groups: use the evidence's parsed 2D people where it has them
            (``keypoint_group``; :meth:`_grouped_poses`).
        centre_match_mm: a parsed 2D person's centre matches a 3D centre when it lies this
            close to the centre's projection (measured at the centre's depth, in mm).
        pose_match_mm: a parsed 2D person matches a first 3D pose when the median distance
            of its joints to the pose's projection is below this (mm at the joints' depth).
        inlier_mm: a view's joint is an inlier of a triangulated joint when it lies this close
            to the joint's projection (mm at the joint's depth).
    """

    def __init__(
        self,
        radius_mm: float = 1100.0,
        threshold_px: float = 20.0,
        reach_mm: float = 1200.0,
        refinements: int = 1,
        use_groups: bool = True,
        centre_match_mm: float = 250.0,
        pose_match_mm: float = 150.0,
        inlier_mm: float = 100.0,
    ):
        lengths = {
            "radius_mm": radius_mm,
            "threshold_px": threshold_px,
            "reach_mm": reach_mm,
            "centre_match_mm": centre_match_mm,
            "pose_match_mm": pose_match_mm,
            "inlier_mm": inlier_mm,
        }
        bad = {k: v for k, v in lengths.items() if not v > 0}
        if bad:
            raise ValueError(f"TriangulationPoseEstimator: {bad} must be positive")
        self.radius_mm = float(radius_mm)
        self.threshold_px = float(threshold_px)
        self.reach_mm = float(reach_mm)
        self.refinements = int(refinements)
        self.use_groups = bool(use_groups)
        self.centre_match_mm = float(centre_match_mm)
        self.pose_match_mm = float(pose_match_mm)
        self.inlier_mm = float(inlier_mm)

    @staticmethod
    def _assign(rank, person, joint, inlier, best_k, num_people, num_joints):
        """Greedy, best rank first: each (person, joint) takes its best hypothesis that still
        has two inlier views whose candidates no other person took (a detected joint is one
        person's; the taken views are dropped from its inliers), so two people close together
        do not both claim the same joint. Returns the hypothesis of each (person, joint)
        ``[P J]`` (``-1`` where none) and the inliers left to each hypothesis ``[H, V]``."""
        kept = inlier.clone()
        order = torch.argsort(rank, descending=True)
        order = order[rank[order] > 0].tolist()
        # Plain lists: the loop reads single entries, which tensors serve slowly (a crowd
        # has ~1e5 hypotheses, most of them skipped once their slot is filled).
        slot = (person * num_joints + joint).tolist()
        inlier_rows, cand = inlier.tolist(), best_k.tolist()
        winner = [-1] * (num_people * num_joints)
        taken: set[tuple[int, int, int]] = set()
        left = num_people * num_joints
        for h in order:
            if winner[slot[h]] >= 0:
                continue
            j = slot[h] % num_joints
            row = cand[h]
            free = [
                v for v, seen in enumerate(inlier_rows[h]) if seen and (v, j, row[v]) not in taken
            ]
            if len(free) < 2:
                continue
            winner[slot[h]] = h
            kept[h] = False
            kept[h, free] = True
            taken.update((v, j, row[v]) for v in free)
            left -= 1
            if left == 0:
                break
        return torch.tensor(winner, dtype=torch.long), kept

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
        evidence joint set (``frame.evidence.joints``).

        With parsed 2D people (``frame.evidence.keypoint_group``) and ``use_groups``, the
        joints come from the people (:meth:`_grouped_poses`); the joints that finds in fewer
        than two views, and every joint of evidence without groups, come from the candidates
        one by one (:meth:`_candidate_poses`), leaving out the candidates of the 2D people
        that serve another person."""
        centres = torch.as_tensor(centres, dtype=frame.cameras.dtype).reshape(-1, 3)
        ev = frame.evidence
        if not self.use_groups or ev.keypoint_group is None or not (ev.keypoint_group >= 0).any():
            return self._candidate_poses(frame, centres)
        grouped, owner = self._grouped_poses(frame, centres)
        found = torch.isfinite(grouped.poses).all(-1)
        if found.all():
            return grouped
        out = self._candidate_poses(frame, centres, needed=~found, owner=owner)
        poses = torch.where(found[..., None], grouped.poses, out.poses)
        rays = grouped.rays
        if rays is not None:
            lost = ~torch.isfinite(poses).all(-1)
            rays = torch.where(lost[..., None, None], rays, float("nan"))
        return InitialPoses(poses, torch.where(found, grouped.confidence, out.confidence), rays)

    def _candidate_poses(
        self,
        frame: Frame,
        centres: Tensor,
        needed: Tensor | None = None,
        owner: Tensor | None = None,
    ) -> InitialPoses:
        """Poses from the candidates of each joint one by one (see the module docstring);
        only the (person, joint) of ``needed [P, J]`` where given (NaN elsewhere), and
        with ``owner [K]`` (the person of each keypoint candidate, ``-1`` none) only from
        candidates of no other person."""
        cams = frame.cameras
        dtype = cams.dtype
        num_joints = get_skeleton(frame.evidence.joints).num_joints
        num_views = frame.num_views
        centres = torch.as_tensor(centres, dtype=dtype).reshape(-1, 3)
        num_people = centres.shape[0]
        nan = torch.full((num_people, num_joints, 3), float("nan"), dtype=dtype)
        if num_people == 0 or num_views < 2 or frame.evidence.keypoints.shape[0] == 0:
            return InitialPoses(nan, torch.zeros(num_people, num_joints, dtype=dtype))
        table, valid, row = _candidate_table(frame, num_joints)  # [V, J, K, 3], [V, J, K] x2
        table = table.to(dtype)

        # Which candidates may belong to each person: near its projected centre.
        centre_px, depth = project(centres, cams, return_depth=True)  # [V, P, 2], [V, P]
        radius_px = cams.K[:, 0, 0, None] * self.radius_mm / depth.clamp_min(1.0)  # [V, P]
        offset = table[None, :, :, :, :2] - centre_px.transpose(0, 1)[:, :, None, None, :]
        near = offset.norm(dim=-1) < radius_px.T[:, :, None, None]  # [P, V, J, K]
        near &= valid[None] & (depth.T > 0)[:, :, None, None]
        if owner is not None:
            # A candidate another person already owns is not this person's.
            own = torch.where(row >= 0, owner[row.clamp_min(0)], -1)  # [V, J, K]
            mine = torch.arange(num_people)[:, None, None, None]
            near &= (own[None] < 0) | (own[None] == mine)

        # Hypotheses: person p, joint j, views va < vb, candidates ka, kb, both near p.
        p, j, view_a, view_b, cand_a, cand_b = _pair_hypotheses(near, needed)
        if p.numel() == 0:
            return InitialPoses(nan, torch.zeros(num_people, num_joints, dtype=dtype))
        pixels = torch.stack([table[view_a, j, cand_a, :2], table[view_b, j, cand_b, :2]], 1)
        pair_cams = cams[torch.stack([view_a, view_b], 1)]  # [H, 2]
        points = _triangulate(pixels[:, :, None, :], pair_cams).points[:, 0]  # [H, 3]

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
            refit = _triangulate(obs, cams, weights=w, mask=w > 0)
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

    # --- parsed 2D people ---------------------------------------------------------------
    def _grouped_poses(self, frame: Frame, centres: Tensor) -> tuple[InitialPoses, Tensor]:
        """Poses from the parsed 2D people: each 3D centre takes, per view, the parsed person
        whose centre lies nearest its projection; the joints are triangulated robustly from
        those people (:meth:`_triangulate_people`); then each centre takes, per view, the
        parsed person nearest the projection of that first pose (median over their common
        joints) and the joints are triangulated again. A 2D person serves one 3D person and
        a 3D person one 2D person per view (greedy, best match first). Also returns the
        3D person owning each keypoint candidate ``[K]`` (through its 2D person; ``-1``
        none)."""
        cams = frame.cameras
        dtype = cams.dtype
        num_joints = get_skeleton(frame.evidence.joints).num_joints
        num_views, num_people = frame.num_views, centres.shape[0]
        people = _people_table(frame.evidence, num_joints)
        nan = torch.full((num_people, num_joints, 3), float("nan"), dtype=dtype)
        owner = torch.full_like(people.of_keypoint, -1)
        if num_people == 0 or num_views < 2 or people.view.numel() == 0:
            return InitialPoses(nan, torch.zeros(num_people, num_joints, dtype=dtype)), owner
        obs = people.joints.to(dtype)  # [N, J, 3]
        focal = cams.K[:, 0, 0].to(dtype)

        centres = self._refine_centres(centres, people, cams)
        # First match: 2D person centres against the projected 3D centres.
        centre_px, depth = project(centres, cams, return_depth=True)  # [V, P, 2], [V, P]
        px_c = centre_px[people.view]  # [N, P, 2]
        mm_per_px = (depth / focal[:, None])[people.view]  # [N, P]
        cost = (px_c - people.centre[:, None, :2].to(dtype)).norm(dim=-1) * mm_per_px
        usable = (people.centre[:, None, 2] > 0) & (depth[people.view] > 0)
        cost = torch.where(usable, cost, torch.full_like(cost, float("inf")))
        chosen = _assign_people(cost.T, people.view, num_views, self.centre_match_mm)
        poses, weight = self._triangulate_people(obs, chosen, cams, centres)

        # Second match: 2D people against the first poses' projections.
        flat = poses.reshape(-1, 3)
        finite = torch.isfinite(flat).all(-1)
        joint_px, joint_depth = project(
            torch.where(finite[:, None], flat, 0.0), cams, return_depth=True
        )
        joint_px = joint_px.view(num_views, num_people, num_joints, 2)[people.view]
        joint_depth = joint_depth.view(num_views, num_people, num_joints)[people.view]
        # [N, P, J]: each 2D person's joints against each pose's projection, in mm.
        dist = (joint_px - obs[:, None, :, :2]).norm(dim=-1)
        dist = dist * joint_depth / focal[people.view][:, None, None]
        common = (obs[:, None, :, 2] > 0) & finite.view(1, num_people, num_joints)
        common &= joint_depth > 0
        dist = torch.where(common, dist, torch.full_like(dist, float("nan")))
        cost = dist.nanmedian(dim=-1).values
        cost = torch.where(common.sum(-1) >= 3, cost, torch.full_like(cost, float("inf")))
        chosen = _assign_people(cost.T, people.view, num_views, self.pose_match_mm)
        poses, weight = self._triangulate_people(obs, chosen, cams, centres)
        confidence = (weight.sum(1) / num_views).clamp(0, 1)
        person_of = torch.full((people.view.numel() + 1,), -1, dtype=torch.long)  # [-1] -> -1
        taken = chosen >= 0
        person_of[chosen[taken]] = torch.nonzero(taken)[:, 0]
        confidence = torch.where(torch.isfinite(poses).all(-1), confidence, 0.0)
        rays = _single_view_rays(obs, chosen, cams, poses)
        return InitialPoses(poses, confidence, rays), person_of[people.of_keypoint]

    def _refine_centres(self, centres: Tensor, people: _People, cams) -> Tensor:
        """Each centre ``[P, 3]`` moved onto the nearest 3D centre that the parsed 2D people's
        centres support (:func:`_centre_clusters`), within ``radius_mm``; a 3D centre goes to
        one given centre only, nearest first, and centres with none stay where they are.

        A matcher's centre can be pulled hundreds of mm off by one wrong view in its cluster
        (an epipolar confusion); the robust clusters put it back on the person."""
        clusters = _centre_clusters(people, cams, self.inlier_mm)
        if clusters.shape[0] == 0 or centres.shape[0] == 0:
            return centres
        dist = torch.cdist(centres, clusters.to(centres.dtype))  # [P, Q]
        refined = centres.clone()
        p, q = torch.nonzero(dist < self.radius_mm, as_tuple=True)
        used_p, used_q = set(), set()
        for i in torch.argsort(dist[p, q], stable=True).tolist():
            a, b = int(p[i]), int(q[i])
            if a in used_p or b in used_q:
                continue
            used_p.add(a)
            used_q.add(b)
            refined[a] = clusters[b]
        return refined

    def _triangulate_people(
        self, obs: Tensor, chosen: Tensor, cams, centres: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Each person's joints from its chosen 2D people, robustly.

        ``obs [N, J, 3]`` the 2D people's joints (score 0 where absent), ``chosen [P, V]``
        the 2D person of each person in each view (``-1`` none). Per joint, every pair of
        views is a hypothesis scored by the views whose joint lies within ``inlier_mm`` of
        its projection (each by its score times ``1 - distance / inlier_mm``), within
        ``reach_mm`` of the centre; the best is refitted by a score-weighted DLT on its
        inliers, then on the inliers of the refit (``refinements`` times). Views that are
        no inlier are dropped: a wrong joint in one view (a parse error, a confusion of
        sides) does not pull the point. Returns poses ``[P, J, 3]`` (NaN with fewer than
        two inlier views) and the inlier weights ``[P, V, J]``.
        """
        num_people, num_views = chosen.shape
        num_joints = obs.shape[1]
        dtype = obs.dtype
        focal = cams.K[:, 0, 0].to(dtype)
        # Observations [V, P J, 3], score 0 where the view has no 2D person or no joint.
        table = obs.new_zeros(num_views, num_people, num_joints, 3)
        has = chosen >= 0
        table[has.T] = obs[chosen.T[has.T]]
        table = table.view(num_views, num_people * num_joints, 3)
        seen = table[..., 2] > 0  # [V, PJ]
        pj = num_people * num_joints
        centre_of = centres.repeat_interleave(num_joints, 0)  # [PJ, 3]

        def support(points):  # [Q, PJ, 3] -> inlier [Q, V, PJ], agreement [Q, V, PJ]
            q = points.shape[0]
            ok = torch.isfinite(points).all(-1)
            safe = torch.where(ok[..., None], points, centre_of)
            px, depth = project(safe.reshape(-1, 3), cams, return_depth=True)
            px, depth = px.view(num_views, q, pj, 2), depth.view(num_views, q, pj)
            dist = (px.transpose(0, 1) - table[None, ..., :2]).norm(dim=-1)  # [Q, V, PJ]
            dist = dist * depth.transpose(0, 1) / focal[None, :, None]
            reach = (safe - centre_of).norm(dim=-1) < self.reach_mm  # [Q, PJ]
            inlier = seen[None] & (depth.transpose(0, 1) > 0) & (dist < self.inlier_mm)
            inlier &= (ok & reach)[:, None, :]
            agreement = (1 - dist / self.inlier_mm).clamp_min(0) * inlier
            return inlier, agreement

        va, vb = torch.triu_indices(num_views, num_views, offset=1)  # [M]
        rays = _rays(table[..., :2], cams)  # [V, PJ, 3] each
        points = triangulate_midpoint(
            rays.origin[va], rays.direction[va], rays.origin[vb], rays.direction[vb]
        ).point  # [M, PJ, 3]
        two = seen[va] & seen[vb]  # [M, PJ]
        points = torch.where(two[..., None], points, float("nan"))
        inlier, agreement = support(points)
        score = (agreement * table[None, ..., 2]).sum(1)  # [M, PJ]
        best = score.argmax(0)  # [PJ]
        keep = inlier[best, :, torch.arange(pj)].T  # [V, PJ]
        found = score.max(0).values > 0
        poses = torch.full((pj, 3), float("nan"), dtype=dtype)
        weight = torch.zeros(num_views, pj, dtype=dtype)
        for _ in range(1 + self.refinements):
            w = table[..., 2] * keep
            refit = _triangulate(table[..., :2], cams, weights=w, mask=keep)
            good = found & refit.valid & (keep.sum(0) >= 2) & torch.isfinite(refit.points).all(-1)
            poses = torch.where(good[:, None], refit.points, float("nan"))
            weight = w * good
            new_keep, _ = support(poses[None])
            new_keep = new_keep[0]
            # Keep the previous inliers where the refit lost support (fewer than two views).
            enough = new_keep.sum(0) >= 2
            keep = torch.where(enough[None], new_keep, keep)
        weight = weight.view(num_views, num_people, num_joints).transpose(0, 1)
        return poses.view(num_people, num_joints, 3), weight
