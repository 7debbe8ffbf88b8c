"""Heatmap fusion's estimator: :class:`HeatmapFusionPoseEstimator` (its settings, who may
explain which candidates, the claim rounds and the passes down the kinematic tree) and the
tree itself (:func:`tree_stages`). The package docstring (:mod:`mvgnn.models.heatmap_fusion`)
describes the estimator; :mod:`~mvgnn.models.heatmap_fusion.lattice` searches each query."""

from __future__ import annotations

import inspect
import math
from functools import lru_cache

import torch
from torch import Tensor

from mvgnn.data.frame import Frame
from mvgnn.geometry import project
from mvgnn.models.descriptors import MODEL_SIGMA
from mvgnn.models.heatmap_fusion.lattice import LatticeSearch
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.skeletons import get_skeleton

__all__ = ["ASSIGNMENTS", "FINALS", "SEARCHES", "HeatmapFusionPoseEstimator", "tree_stages"]

#: Ways of giving the 2D candidates to people (see the package docstring).
ASSIGNMENTS = ("claim", "nearest", "none")
#: Where the lattices lie (see the package docstring).
SEARCHES = ("tree", "centre")
#: The final point of the last lattice level.
FINALS = ("argmax", "soft_argmax")


@lru_cache
def tree_stages(joints: str) -> tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]:
    """The joints of skeleton ``joints`` by depth in its limb tree from the hip centre:
    ``(joints, parents)`` per stage, the root's parent ``-1`` (the person's centre). A
    skeleton without ``hip_centre`` is one stage of root joints."""
    skeleton = get_skeleton(joints)
    if "hip_centre" not in skeleton.joints:
        everything = tuple(range(skeleton.num_joints))
        return ((everything, (-1,) * skeleton.num_joints),)
    root = skeleton.index("hip_centre")
    parent, stages, frontier = {root: -1}, [((root,), (-1,))], [root]
    while frontier:
        children = []
        for a in frontier:
            for limb in skeleton.limbs:
                if a in limb:
                    b = limb[1] if limb[0] == a else limb[0]
                    if b not in parent:
                        parent[b] = a
                        children.append(b)
        if children:
            stages.append((tuple(children), tuple(parent[b] for b in children)))
        frontier = children
    return tuple(stages)


class HeatmapFusionPoseEstimator:
    """Learning-free initial poses by fusing each joint's heatmaps on coarse-to-fine lattices.

    Args:
        search: ``"tree"`` or ``"centre"`` (see the package docstring).
        side_mm: with ``search="centre"``, the side of every joint's first cube (mm).
        root_side_mm: with ``search="tree"``, the side of the root joint's first cube
            around the centre (mm): it absorbs the centre's error and the offset between a
            dataset's root and the detector's mid-hip.
        bone_mm: with ``search="tree"``, how far a joint may lie from its parent (mm, per
            axis; the longest canonical15 bone, the spine, is ~550 mm).
        points_per_axis: lattice points per axis of every level (``n``; ``n^3`` per level).
        levels: lattice levels, each around the previous level's argmax.
        shrink: side of a level over the previous one's; at least ``2 / (n - 1)`` so that a
            level covers the previous level's lattice neighbours of its argmax.
        sigma_px: Gaussian width of every candidate (image px); by default the fixed width
            of :func:`~mvgnn.models.descriptors.frame_features` (VoxelPose's 16.97 px), which
            real detections (no person grouping, so no scale-adaptive width) need too.
        lattice_blur: a level's Gaussians are widened to ``sqrt(sigma^2 + (blur s)^2)`` with
            ``s`` the lattice step projected into the view (px, at the cube centre's depth):
            a lattice coarser than the Gaussians would step over their peaks; 0 keeps
            ``sigma_px`` at every level.
        final: ``"argmax"`` or ``"soft_argmax"`` (the last level's 3 x 3 x 3 neighbourhood of
            its argmax, weighted by score above the neighbourhood's minimum).
        assignment: ``"claim"``, ``"nearest"`` or ``"none"`` (see the package docstring).
        share_ratio: with ``"claim"``, who may share a candidate (see the package docstring;
            ``inf``: everyone within ``radius_mm``).
        reach_weight: the prior's weight, in units of one view's full support per half side
            of the cube (0: none).
        reassign_passes: passes that give the candidates again by the previous pass's
            estimates (each searches again the joints whose candidates, or whose ancestors,
            changed).
        radius_mm: a candidate is nobody's beyond this distance (mm at the centre's depth)
            from every person's centre.
        min_views: a joint is found when this many views support its optimum.
        support_sigmas: see ``min_views``.

    ``confidence [P, J]`` is the fused score at the optimum (with ``sigma_px``) over the
    number of views, in [0, 1]; 0 where the joint was not found.
    """

    def __init__(
        self,
        search: str = "tree",
        side_mm: float = 2000.0,
        root_side_mm: float = 1000.0,
        bone_mm: float = 600.0,
        points_per_axis: int = 10,
        levels: int = 5,
        shrink: float = 0.3,
        sigma_px: float = MODEL_SIGMA.fallback_px,
        lattice_blur: float = 1.0,
        final: str = "argmax",
        assignment: str = "claim",
        share_ratio: float = 2.0,
        reach_weight: float = 1.0,
        reassign_passes: int = 0,
        radius_mm: float = 1100.0,
        min_views: int = 1,
        support_sigmas: float = 2.0,
    ):
        name = "HeatmapFusionPoseEstimator"
        positive = {
            "side_mm": side_mm, "root_side_mm": root_side_mm, "bone_mm": bone_mm,
            "sigma_px": sigma_px, "radius_mm": radius_mm, "support_sigmas": support_sigmas,
        }  # fmt: skip
        for key, value in positive.items():
            if not value > 0:
                raise ValueError(f"{name}: {key} {value} must be positive")
        if not share_ratio >= 1:
            raise ValueError(f"{name}: share_ratio {share_ratio} must be >= 1")
        if int(points_per_axis) != points_per_axis or points_per_axis < 3:
            raise ValueError(f"{name}: points_per_axis {points_per_axis} must be an integer >= 3")
        for key, value, low in (("levels", levels, 1), ("min_views", min_views, 1),
                                ("reassign_passes", reassign_passes, 0)):  # fmt: skip
            if int(value) != value or value < low:
                raise ValueError(f"{name}: {key} {value} must be an integer >= {low}")
        if not 2.0 / (points_per_axis - 1) <= shrink < 1.0:
            raise ValueError(
                f"{name}: shrink {shrink} must lie in [2 / (points_per_axis - 1), 1) = "
                f"[{2.0 / (points_per_axis - 1):.3f}, 1) so that a level covers the lattice "
                "neighbours of the previous level's argmax"
            )
        for key, value in (("lattice_blur", lattice_blur), ("reach_weight", reach_weight)):
            if not value >= 0:
                raise ValueError(f"{name}: {key} {value} must be >= 0")
        for key, value, allowed in (("search", search, SEARCHES), ("final", final, FINALS),
                                    ("assignment", assignment, ASSIGNMENTS)):  # fmt: skip
            if value not in allowed:
                raise ValueError(f"{name}: {key} {value!r}, expected one of {allowed}")
        # Every setting is kept as its default's type: a YAML or tensor value becomes a plain
        # number or string (what the search's arithmetic and the threshold cache's key want).
        given = locals()
        for key, parameter in inspect.signature(HeatmapFusionPoseEstimator).parameters.items():
            setattr(self, key, type(parameter.default)(given[key]))

    @property
    def _lattice(self) -> LatticeSearch:
        """The search of the queries' optima under this estimator's settings."""
        return LatticeSearch(
            points_per_axis=self.points_per_axis, levels=self.levels, shrink=self.shrink,
            sigma_px=self.sigma_px, lattice_blur=self.lattice_blur, final=self.final,
            reach_weight=self.reach_weight, min_views=self.min_views,
            support_sigmas=self.support_sigmas,
        )  # fmt: skip

    # --- exclusivity -----------------------------------------------------------------------

    def _owners(self, frame: Frame, reference: Tensor, centres: Tensor, ratio: float):
        """Which people each candidate may explain, ``[P, K]`` bool: those whose centre
        ``[P, 3]`` lies within ``radius_mm`` of it (mm at the centre's depth) and whose
        reference point of its joint (``reference [P, J, 3]`` mm) projects within ``ratio``
        times the nearest such person's distance (mm at the reference's depth); ``ratio=1``
        gives each candidate to its nearest person only, ``inf`` to everyone near."""
        ev = frame.evidence
        cams = frame.cameras
        num_people = reference.shape[0]
        view, joint = ev.keypoint_view, ev.keypoint_joint
        focal = cams.K[view, 0, 0, None]  # [K, 1]
        xy = ev.keypoints[:, None, :2].to(reference)

        def distance(points: Tensor, joints: Tensor) -> Tensor:
            """Each candidate's distance ``[K, P]`` (mm) to the people's ``points``."""
            pixels, depth = project(points.reshape(-1, 3), cams, return_depth=True)
            pixels = pixels.view(ev.num_views, num_people, -1, 2)
            depth = depth.view(ev.num_views, num_people, -1)
            at, z = pixels[view, :, joints], depth[view, :, joints]  # [K, P, 2], [K, P]
            return torch.where(z > 0, (xy - at).norm(dim=-1) * z / focal, math.inf)

        near = distance(centres[:, None, :], torch.zeros_like(joint)) < self.radius_mm
        if ratio == math.inf:
            return near.T
        cost = torch.where(near, distance(reference, joint), math.inf)
        if ratio > 1:
            return (near & (cost <= ratio * cost.amin(dim=1, keepdim=True))).T
        own = torch.zeros_like(near)
        own[torch.arange(own.shape[0]), cost.argmin(dim=1)] = True
        return (own & near).T

    def _anchors(self, joints: str, poses: Tensor, centres: Tensor) -> tuple[Tensor, Tensor]:
        """Each person's reference point of each joint ``[P, J, 3]`` (mm): its estimate
        where found, else its parent's reference (the centre at the root); and how far the
        joint may lie from that point ``[P, J]`` (mm: 0 where found, else the parent's
        reach plus ``bone_mm``, half ``root_side_mm`` at the root)."""
        anchor = poses.clone()
        reach = torch.zeros(poses.shape[:2], dtype=poses.dtype)
        for stage, parents in tree_stages(joints):
            for j, parent in zip(stage, parents, strict=True):
                if parent < 0:
                    fallback, far = centres, torch.full_like(reach[:, j], self.root_side_mm / 2)
                else:
                    fallback, far = anchor[:, parent], reach[:, parent] + self.bone_mm
                missing = ~torch.isfinite(poses[:, j]).all(-1)
                anchor[missing, j] = fallback[missing]
                reach[missing, j] = far[missing]
        return anchor, reach

    # --- passes ----------------------------------------------------------------------------

    def _claim(self, frame, owners, wanted, start_side, num_joints, claimed) -> dict:
        """Claim and suppress: the queries ``wanted [P J]`` search the candidates of
        ``owners [P, K]`` that no one has claimed (``claimed [K]``, updated in place); of the
        found queries whose supporters overlap, the best ranked claims its supporters and
        the others search again without them, until none is left in conflict.

        Returns the found queries' ``query``, ``optimum`` and ``fused`` (see
        :meth:`LatticeSearch.solve`).
        """
        lattice = self._lattice
        pending = wanted.clone()
        accepted: dict[str, list[Tensor]] = {"query": [], "optimum": [], "fused": []}
        while bool(pending.any()):
            result = lattice.solve(frame, owners & ~claimed, pending, start_side, num_joints)
            if result["query"].numel() == 0:
                break
            found = result["found"]
            query, supporters = result["query"][found], result["supporters"][found].float()
            rank = result["fused"][found] - self.reach_weight * result["reach"][found]
            order = torch.empty_like(query)
            order[torch.argsort(rank, descending=True)] = torch.arange(query.numel())
            overlap = (supporters @ supporters.T) > 0  # [F, F]
            beaten = (overlap & (order[:, None] < order[None, :])).any(0)
            for key in accepted:
                accepted[key].append(result[key][found][~beaten])
            claimed |= supporters[~beaten].any(0)
            pending[:] = False
            pending[query[beaten]] = True
        if not accepted["query"]:
            return {"query": torch.zeros(0, dtype=torch.long)}
        return {key: torch.cat(value) for key, value in accepted.items()}

    def _pass(self, frame, centres, owners, redo, poses, confidence) -> None:
        """Search again the queries ``redo [P J]`` (in place: ``poses [P J, 3]``, NaN where
        not found, and ``confidence [P J]``) from the candidates of ``owners [P, K]``, stage
        by stage down the tree with ``search="tree"``."""
        num_people = centres.shape[0]
        num_joints = poses.shape[0] // num_people
        joints = frame.evidence.joints
        claim = self.assignment == "claim"
        claimed = torch.zeros(owners.shape[1], dtype=torch.bool)
        lattice = self._lattice

        def solve(wanted: Tensor, start_side) -> None:
            poses[wanted], confidence[wanted] = math.nan, 0.0
            if claim:
                result = self._claim(frame, owners, wanted, start_side, num_joints, claimed)
            else:
                result = lattice.solve(frame, owners, wanted, start_side, num_joints)
                if result["query"].numel():
                    result = {k: result[k][result["found"]] for k in ("query", "optimum", "fused")}
            query = result["query"]
            if query.numel():
                poses[query] = result["optimum"]
                confidence[query] = (result["fused"] / frame.num_views).clamp(0, 1)

        if claim:
            # Candidates that support the joints this pass leaves as they are stay theirs.
            kept = ~redo & torch.isfinite(poses).all(-1)
            if bool(kept.any()):
                tables = lattice.pairs(frame, owners, kept, num_joints)
                claimed |= lattice.supporters(frame, tables, poses[tables["query"]])
        if self.search == "centre":
            side = torch.full((num_people * num_joints,), self.side_mm, dtype=centres.dtype)
            solve(redo, lambda q: (centres[q // num_joints], side[q]))
            return
        parent_of = torch.full((num_joints,), -1, dtype=torch.long)
        for stage, parents in tree_stages(joints):
            parent_of[list(stage)] = torch.tensor(parents)
        redo = redo.view(num_people, num_joints)
        for stage, _ in tree_stages(joints):
            wanted = torch.zeros_like(redo)
            wanted[:, list(stage)] = redo[:, list(stage)]
            if not bool(wanted.any()):
                continue
            anchor, reach = self._anchors(joints, poses.view(num_people, num_joints, 3), centres)

            def start_side(query, anchor=anchor, reach=reach):
                person, parent = query // num_joints, parent_of[query % num_joints]
                root = parent < 0
                parent = parent.clamp_min(0)
                start = torch.where(root[:, None], centres[person], anchor[person, parent])
                half = torch.where(
                    root, self.root_side_mm / 2, reach[person, parent] + self.bone_mm
                )
                return start, 2 * half

            solve(wanted.view(-1), start_side)
            # The cubes of a joint's children sit on it: they follow it.
            redo |= wanted[:, parent_of.clamp_min(0)] & (parent_of >= 0)

    @torch.inference_mode()
    def __call__(self, frame: Frame, centres: Tensor) -> InitialPoses:
        """Initial poses ``[P, J, 3]`` (mm) of the people at ``centres [P, 3]`` (mm) in the
        frame's evidence joint set (``frame.evidence.joints``)."""
        dtype = frame.cameras.dtype
        centres = torch.as_tensor(centres)
        if centres.dim() != 2 or centres.shape[1] != 3:
            raise ValueError(
                f"HeatmapFusionPoseEstimator: centres has shape {tuple(centres.shape)}, "
                "expected [P, 3] (mm)"
            )
        centres = centres.to(dtype)
        joints = frame.evidence.joints
        num_joints = get_skeleton(joints).num_joints
        num_people = centres.shape[0]
        poses = torch.full((num_people * num_joints, 3), math.nan, dtype=dtype)
        confidence = torch.zeros(num_people * num_joints, dtype=dtype)
        if num_people == 0 or frame.evidence.keypoints.shape[0] == 0:
            return InitialPoses(poses.view(-1, num_joints, 3), confidence.view(-1, num_joints))
        ratio = {"claim": self.share_ratio, "nearest": 1.0, "none": math.inf}[self.assignment]
        reference = centres[:, None, :].expand(-1, num_joints, -1)
        owners = self._owners(frame, reference, centres, ratio)
        redo = torch.ones(num_people * num_joints, dtype=torch.bool)
        self._pass(frame, centres, owners, redo, poses, confidence)
        for _ in range(self.reassign_passes if self.assignment != "none" else 0):
            # Candidates go to the people whose estimates of their joints lie nearest: an
            # arm stretched towards a neighbour lies nearer the neighbour's centre.
            anchor, _ = self._anchors(joints, poses.view(-1, num_joints, 3), centres)
            again = self._owners(frame, anchor, centres, ratio)
            changed = torch.zeros(num_people, num_joints, dtype=torch.long)
            changed.index_add_(1, frame.evidence.keypoint_joint, (again != owners).long())
            owners, redo = again, changed.view(-1) > 0
            if not bool(redo.any()):
                break
            self._pass(frame, centres, owners, redo, poses, confidence)
        return InitialPoses(poses.view(-1, num_joints, 3), confidence.view(-1, num_joints))
