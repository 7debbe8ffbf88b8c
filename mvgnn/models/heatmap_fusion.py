"""The learning-free heatmap-fusion estimator of initial poses (issue 6).

For each person and joint, a cubic lattice is projected into every view; a lattice point
``X`` scores ``sum over the views that see X of H[v, j](pi_v X)`` (a view sees ``X`` when
``X`` lies in front of it and projects inside its image), the joint's heatmap at ``X``'s
projection: a Gaussian of width ``sigma_px`` per candidate times its score, max over the
person's candidates, as :mod:`mvgnn.data.heatmaps` defines it. Less ``reach_weight`` times
the distance from the cube's centre over its half side: a prior that, of two peaks, prefers
the one where the skeleton expects the joint. The best point becomes the centre of a lattice
``shrink`` times smaller, ``levels`` times; the last level's argmax, or a soft-argmax over
its 3 x 3 x 3 neighbourhood, is the joint. A view supports the optimum when one of the
person's candidates lies within ``support_sigmas`` sigma of its projection; a joint with
fewer than ``min_views`` supporting views is not found (NaN). With the default
``min_views=1`` a joint seen in one view only lies on that view's ray, where the prior puts
it (nearest the parent), with a low confidence: NaN only where no view has evidence for it.

Where the lattices lie (``search``): ``"tree"`` searches the joints stage by stage down the
kinematic tree from the hip centre, each in a cube around its parent's estimate, reaching
``bone_mm`` further per missing ancestor (the root in a cube of side ``root_side_mm`` around
the centre); ``"centre"`` searches every joint at once in a cube of side ``side_mm`` around
the centre.

Exclusivity (``assignment``), a 2D candidate explains one person's joint only:

* ``"claim"`` (default): a candidate may explain the people whose centres project within
  ``share_ratio`` times the nearest person's distance of it (pixel distances scaled by the
  centre's depth into mm, ``|du| z / f``, within ``radius_mm``). All queries (person,
  joint) search at once; where two found optima share supporting candidates, the better
  (higher objective) claims its supporters and the other searches again without them, until
  no conflict is left. This resolves what the nearest centre cannot: a person standing
  behind another in one view, whose centre projects onto the other's arm there.
* ``"nearest"``: each candidate goes to the person whose centre (then, with
  ``reassign_passes``, whose estimate of the candidate's joint, or where not found its
  nearest found ancestor's) projects nearest.
* ``"none"``: every candidate within ``radius_mm`` is every person's: two people close
  together then take the same arm, whose heatmap peaks there for both.

Each query's heatmaps are evaluated from its own candidates only (not the shared heatmaps
of :func:`~mvgnn.models.descriptors.frame_features`), in flat tables: all queries of a
stage, their lattice points, views and candidates are one batched computation; python loops
run over stages, lattice levels and claim rounds only. See experiments/compare_initial_poses.py
and experiments/results/initial_poses.md for the measured choices.
"""

from __future__ import annotations

import math
from functools import lru_cache

import torch
from torch import Tensor

from mvgnn.data.frame import Frame
from mvgnn.data.heatmaps import cut_exp
from mvgnn.geometry import Camera, in_image, project
from mvgnn.models.descriptors import MODEL_SIGMA
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.skeletons import get_skeleton

__all__ = ["ASSIGNMENTS", "FINALS", "SEARCHES", "HeatmapFusionPoseEstimator", "tree_stages"]

#: Ways of giving the 2D candidates to people (see the module docstring).
ASSIGNMENTS = ("claim", "nearest", "none")
#: Where the lattices lie (see the module docstring).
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
        search: ``"tree"`` or ``"centre"`` (see the module docstring).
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
        assignment: ``"claim"``, ``"nearest"`` or ``"none"`` (see the module docstring).
        share_ratio: with ``"claim"``, who may share a candidate (see the module docstring;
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
        self.search = search
        self.side_mm = float(side_mm)
        self.root_side_mm = float(root_side_mm)
        self.bone_mm = float(bone_mm)
        self.points_per_axis = int(points_per_axis)
        self.levels = int(levels)
        self.shrink = float(shrink)
        self.sigma_px = float(sigma_px)
        self.lattice_blur = float(lattice_blur)
        self.final = final
        self.assignment = assignment
        self.reassign_passes = int(reassign_passes)
        self.share_ratio = float(share_ratio)
        self.reach_weight = float(reach_weight)
        self.radius_mm = float(radius_mm)
        self.min_views = int(min_views)
        self.support_sigmas = float(support_sigmas)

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

    # --- flat tables -----------------------------------------------------------------------

    def _pairs(self, frame: Frame, owners: Tensor, wanted: Tensor, num_joints: int) -> dict:
        """The flat tables of the queries ``wanted [P J]`` (``person * J + joint``) whose
        person owns candidates (``owners [P, K]``) of the joint in ``min_views`` views.

        A pair is a (query, view) with such candidates, an entry one of those candidates.
        Returns ``query [Q]``, ``pair_query [A]``, ``pair_view [A]``, ``entry_pair [E]``,
        ``entry [E, 3]`` (x px, y px, score clamped to [0, 1]) and ``entry_candidate [E]``
        (its row in the evidence).
        """
        ev = frame.evidence
        num_views = ev.num_views
        person, cand = torch.nonzero(owners, as_tuple=True)
        slot = person * num_joints + ev.keypoint_joint[cand]
        keep = wanted[slot]
        cand, slot = cand[keep], slot[keep]
        pair_keys, entry_pair = torch.unique(slot * num_views + ev.keypoint_view[cand],
                                             return_inverse=True)  # fmt: skip
        query, pair_query = torch.unique(pair_keys // num_views, return_inverse=True)
        enough = torch.bincount(pair_query, minlength=len(query)) >= self.min_views
        pair_keep = enough[pair_query]
        entry_keep = pair_keep[entry_pair]
        rows = ev.keypoints[cand[entry_keep]].to(frame.cameras.dtype)
        return {
            "query": query[enough],
            "pair_query": (torch.cumsum(enough.long(), 0) - 1)[pair_query[pair_keep]],
            "pair_view": pair_keys[pair_keep] % num_views,
            "entry_pair": (torch.cumsum(pair_keep.long(), 0) - 1)[entry_pair[entry_keep]],
            "entry": torch.cat([rows[:, :2], rows[:, 2:].clamp(0, 1)], dim=1),
            "entry_candidate": cand[entry_keep],
        }

    # --- fusion ----------------------------------------------------------------------------

    @staticmethod
    def _pair_values(
        points: Tensor, tables: dict, sigma: Tensor, cams: Camera
    ) -> tuple[Tensor, Tensor]:
        """Each pair's heatmap at its query's ``points [Q, N, 3]`` (mm), with Gaussian widths
        ``sigma [A]`` (px).

        Returns ``values [A, N]`` (0 where the view does not see the point: behind the
        camera or outside the image) and each entry's squared distance to the point's
        projection in units of sigma ``[E, N]`` (inf where the view does not see it).
        """
        view = tables["pair_view"]
        pixels, depth = project(points[tables["pair_query"]], cams[view], return_depth=True)
        sees = in_image(pixels, depth, cams.image_size[view])  # [A, N]
        entry, entry_pair = tables["entry"], tables["entry_pair"]
        at = pixels[entry_pair]  # [E, N, 2]
        dx = at[..., 0] - entry[:, 0, None]
        dy = at[..., 1] - entry[:, 1, None]
        scaled = (dx * dx + dy * dy) / (sigma[entry_pair, None] ** 2)  # [E, N]
        scaled = torch.where(sees[entry_pair], scaled, math.inf)
        value = entry[:, 2, None] * cut_exp(-0.5 * scaled)
        index = entry_pair[:, None].expand_as(value)
        values = pixels.new_zeros(depth.shape).scatter_reduce_(0, index, value, "amax")
        return values, scaled

    def _unit_lattice(self, dtype) -> Tensor:
        """``[n^3, 3]`` points of the unit cube ``[-1/2, 1/2]^3``, index ``(x n + y) n + z``."""
        axis = torch.linspace(-0.5, 0.5, self.points_per_axis, dtype=dtype)
        return torch.stack(torch.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)

    def _search(self, start: Tensor, side: Tensor, tables: dict, cams: Camera) -> Tensor:
        """The optimum ``[Q, 3]`` (mm) of each query, coarse to fine from cubes centred at
        ``start [Q, 3]`` with sides ``side [Q]`` (mm), under the prior centred there."""
        n = self.points_per_axis
        unit = self._unit_lattice(start.dtype)
        rows = torch.arange(start.shape[0])
        view, pair_query = tables["pair_view"], tables["pair_query"]
        focal = cams.K[view, 0, 0]  # [A]
        half = side / 2
        cube, side = start, side.clone()
        for _ in range(self.levels):
            depth = project(cube[pair_query, None], cams[view], return_depth=True)[1][:, 0]
            step_px = self.lattice_blur * (side / (n - 1))[pair_query] * focal
            sigma = (self.sigma_px**2 + (step_px / depth.clamp_min(1.0)) ** 2).sqrt()  # [A]
            points = cube[:, None, :] + side[:, None, None] * unit  # [Q, N, 3]
            values, _ = self._pair_values(points, tables, sigma, cams)
            fused = values.new_zeros(points.shape[:2]).index_add_(0, pair_query, values)
            if self.reach_weight > 0:
                reach = (points - start[:, None, :]).norm(dim=-1) / half[:, None]
                fused = fused - self.reach_weight * reach
            best = fused.argmax(dim=-1)  # [Q]
            cube = points[rows, best]
            side *= self.shrink
        if self.final == "soft_argmax":
            cube = self._soft_argmax(points, fused, best)
        return cube

    def _soft_argmax(self, points: Tensor, fused: Tensor, best: Tensor) -> Tensor:
        """The mean of the 3 x 3 x 3 lattice neighbours of the argmax ``best [Q]`` of
        ``fused [Q, N]`` at ``points [Q, N, 3]``, weighted by their score above the
        neighbourhood's minimum (a peak symmetric about a point between lattice points gives
        that point; the argmax where all are equal)."""
        n = self.points_per_axis
        ix, iy, iz = best // (n * n), (best // n) % n, best % n
        shift = torch.arange(-1, 2)
        dx, dy, dz = (d.reshape(-1) for d in torch.meshgrid(shift, shift, shift, indexing="ij"))
        nx = (ix[:, None] + dx).clamp(0, n - 1)
        ny = (iy[:, None] + dy).clamp(0, n - 1)
        nz = (iz[:, None] + dz).clamp(0, n - 1)
        neighbours = (nx * n + ny) * n + nz  # [Q, 27]
        score = fused.gather(1, neighbours)
        weight = score - score.amin(dim=-1, keepdim=True)
        where = points.gather(1, neighbours[..., None].expand(-1, -1, 3))  # [Q, 27, 3]
        total = weight.sum(-1, keepdim=True)
        mean = (weight[..., None] * where).sum(1) / total.clamp_min(1e-12)
        argmax = points[torch.arange(best.shape[0]), best]
        return torch.where(total > 0, mean, argmax)

    # --- passes ----------------------------------------------------------------------------

    def _solve(self, frame, owners, wanted, start_side, num_joints) -> dict:
        """Search the queries ``wanted [P J]`` among the candidates of ``owners [P, K]``;
        ``start_side(query) -> (start [Q, 3], side [Q])`` places their first cubes.

        Returns per query with candidates in ``min_views`` views: ``query [Q]``, ``optimum
        [Q, 3]`` (mm), ``fused [Q]`` (the sum over the views at the optimum, ``sigma_px``),
        ``reach [Q]`` (the optimum's distance from its first cube's centre over the cube's
        half side), ``found [Q]`` and ``supporters [Q, K]`` (the candidates within
        ``support_sigmas`` sigma of the optimum's projection).
        """
        tables = self._pairs(frame, owners, wanted, num_joints)
        query = tables["query"]
        num_queries = query.numel()
        cams = frame.cameras
        if num_queries == 0:
            return {"query": query}
        start, side = start_side(query)
        optimum = self._search(start, side, tables, cams)
        sigma = torch.full_like(tables["pair_view"], self.sigma_px, dtype=cams.dtype)
        values, scaled = self._pair_values(optimum[:, None], tables, sigma, cams)
        close = scaled[:, 0] <= self.support_sigmas**2  # [E]
        pair_query, entry_pair = tables["pair_query"], tables["entry_pair"]
        seen = torch.zeros(pair_query.numel(), dtype=torch.long)
        seen[entry_pair[close]] = 1
        support = torch.zeros(num_queries, dtype=torch.long).index_add_(0, pair_query, seen)
        supporters = torch.zeros(num_queries, owners.shape[1], dtype=torch.bool)
        supporters[pair_query[entry_pair[close]], tables["entry_candidate"][close]] = True
        return {
            "query": query,
            "optimum": optimum,
            "fused": values.new_zeros(num_queries).index_add_(0, pair_query, values[:, 0]),
            "reach": (optimum - start).norm(dim=-1) / (side / 2),
            "found": support >= self.min_views,
            "supporters": supporters,
        }

    def _claim(self, frame, owners, wanted, start_side, num_joints, claimed) -> dict:
        """Claim and suppress: the queries ``wanted [P J]`` search the candidates of
        ``owners [P, K]`` that no one has claimed (``claimed [K]``, updated in place); of the
        found queries whose supporters overlap, the best ranked claims its supporters and
        the others search again without them, until none is left in conflict.

        Returns the found queries' ``query``, ``optimum`` and ``fused`` (see :meth:`_solve`).
        """
        pending = wanted.clone()
        accepted: dict[str, list[Tensor]] = {"query": [], "optimum": [], "fused": []}
        while bool(pending.any()):
            result = self._solve(frame, owners & ~claimed, pending, start_side, num_joints)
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

        def solve(wanted: Tensor, start_side) -> None:
            poses[wanted], confidence[wanted] = math.nan, 0.0
            if claim:
                result = self._claim(frame, owners, wanted, start_side, num_joints, claimed)
            else:
                result = self._solve(frame, owners, wanted, start_side, num_joints)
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
                tables = self._pairs(frame, owners, kept, num_joints)
                claimed |= self._supporters(frame, tables, poses[tables["query"]])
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

    def _supporters(self, frame, tables: dict, points: Tensor) -> Tensor:
        """``[K]``: the candidates of ``tables`` within ``support_sigmas`` sigma of the
        projection of their query's point ``points [Q, 3]``."""
        out = torch.zeros(frame.evidence.keypoints.shape[0], dtype=torch.bool)
        if tables["query"].numel() == 0:
            return out
        sigma = torch.full_like(tables["pair_view"], self.sigma_px, dtype=frame.cameras.dtype)
        _, scaled = self._pair_values(points[:, None], tables, sigma, frame.cameras)
        out[tables["entry_candidate"][scaled[:, 0] <= self.support_sigmas**2]] = True
        return out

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
