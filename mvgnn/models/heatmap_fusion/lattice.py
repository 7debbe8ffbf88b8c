"""Heatmap fusion's search of one joint of one person (a query) on the heatmaps of its own
candidates: the flat tables of the queries, their views and candidates
(:meth:`LatticeSearch.pairs`), the fused heatmaps at lattice points
(:meth:`LatticeSearch.pair_values`), the coarse-to-fine search (:meth:`LatticeSearch.search`)
and each optimum with the views and candidates that support it
(:meth:`LatticeSearch.solve`). The package docstring (:mod:`mvgnn.models.heatmap_fusion`)
describes the search."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from mvgnn.data.frame import Frame
from mvgnn.data.heatmaps import cut_exp
from mvgnn.geometry import Camera, in_image, project

__all__ = ["LatticeSearch"]


@dataclass(frozen=True)
class LatticeSearch:
    """The search of the queries' optima under the settings of
    :class:`~mvgnn.models.heatmap_fusion.HeatmapFusionPoseEstimator` of the same names (see
    its arguments): a query is ``person * J + joint``, ``J`` the frame's evidence joints."""

    points_per_axis: int
    levels: int
    shrink: float
    sigma_px: float
    lattice_blur: float
    final: str
    reach_weight: float
    min_views: int
    support_sigmas: float

    # --- flat tables -----------------------------------------------------------------------

    def pairs(self, frame: Frame, owners: Tensor, wanted: Tensor, num_joints: int) -> dict:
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
    def pair_values(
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

    def search(self, start: Tensor, side: Tensor, tables: dict, cams: Camera) -> Tensor:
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
            values, _ = self.pair_values(points, tables, sigma, cams)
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

    # --- the optimum and its support -------------------------------------------------------

    def solve(self, frame, owners, wanted, start_side, num_joints) -> dict:
        """Search the queries ``wanted [P J]`` among the candidates of ``owners [P, K]``;
        ``start_side(query) -> (start [Q, 3], side [Q])`` places their first cubes.

        Returns per query with candidates in ``min_views`` views: ``query [Q]``, ``optimum
        [Q, 3]`` (mm), ``fused [Q]`` (the sum over the views at the optimum, ``sigma_px``),
        ``reach [Q]`` (the optimum's distance from its first cube's centre over the cube's
        half side), ``found [Q]`` and ``supporters [Q, K]`` (the candidates within
        ``support_sigmas`` sigma of the optimum's projection).
        """
        tables = self.pairs(frame, owners, wanted, num_joints)
        query = tables["query"]
        num_queries = query.numel()
        cams = frame.cameras
        if num_queries == 0:
            return {"query": query}
        start, side = start_side(query)
        optimum = self.search(start, side, tables, cams)
        sigma = torch.full_like(tables["pair_view"], self.sigma_px, dtype=cams.dtype)
        values, scaled = self.pair_values(optimum[:, None], tables, sigma, cams)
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

    def supporters(self, frame, tables: dict, points: Tensor) -> Tensor:
        """``[K]``: the candidates of ``tables`` within ``support_sigmas`` sigma of the
        projection of their query's point ``points [Q, 3]``."""
        out = torch.zeros(frame.evidence.keypoints.shape[0], dtype=torch.bool)
        if tables["query"].numel() == 0:
            return out
        sigma = torch.full_like(tables["pair_view"], self.sigma_px, dtype=frame.cameras.dtype)
        _, scaled = self.pair_values(points[:, None], tables, sigma, frame.cameras)
        out[tables["entry_candidate"][scaled[:, 0] <= self.support_sigmas**2]] = True
        return out
