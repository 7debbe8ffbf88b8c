"""The first way to a person's joints, from parsed 2D people (``Evidence2D.keypoint_group``):
the table of the 2D people, the centres put back on the people the 2D centres support
(:func:`_centre_clusters`), one 2D person per view for each centre (:func:`_assign_people`),
and the undistortion-aware triangulation and rays both ways use.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from mvgnn.data.frame import ranks_in_groups
from mvgnn.geometry import pixel_rays, project, triangulate, triangulate_midpoint
from mvgnn.geometry.projection import DEFAULT_UNDISTORT_ITERATIONS
from mvgnn.skeletons import get_skeleton


def _undistort_iterations(cams) -> int:
    """None for cameras without distortion: undistortion is most of the time of a small
    triangulation."""
    return DEFAULT_UNDISTORT_ITERATIONS if bool((cams.dist != 0).any()) else 0


def _triangulate(pixels: Tensor, cams, **kwargs):
    """:func:`~mvgnn.geometry.triangulate` with :func:`_undistort_iterations`."""
    return triangulate(pixels, cams, iterations=_undistort_iterations(cams), **kwargs)


def _rays(pixels: Tensor, cams):
    """World rays of pixels ``[V, N, 2]`` (origin, direction ``[V, N, 3]``)."""
    return pixel_rays(pixels, cams, iterations=_undistort_iterations(cams))


class _People(NamedTuple):
    """The parsed 2D people of a frame: ``joints [N, J, 3]`` (x px, y px, score; score 0
    where the person has no candidate of the joint), ``view [N]``, ``centre [N, 3]`` (the
    person's centre candidate, score 0 where it has none) and the 2D person of each keypoint
    candidate ``of_keypoint [K]`` (``-1`` ungrouped)."""

    joints: Tensor
    view: Tensor
    centre: Tensor
    of_keypoint: Tensor


def _people_table(ev, num_joints: int) -> _People:
    """The 2D people of evidence with ``keypoint_group``; of two candidates of one joint in
    one person, the better scoring. A person's centre is its centre candidate
    (``centre_group``), else its hip_centre candidate."""
    grouped = ev.keypoint_group >= 0
    num_groups = int(ev.keypoint_group.max()) + 1 if ev.keypoint_group.numel() else 0
    if ev.centre_group is not None and ev.centre_group.numel():
        num_groups = max(num_groups, int(ev.centre_group.max()) + 1)
    key = ev.keypoint_view[grouped] * num_groups + ev.keypoint_group[grouped]
    keys, person = torch.unique(key, return_inverse=True)
    rows = ev.keypoints[grouped]
    slot = person * num_joints + ev.keypoint_joint[grouped]
    # Best score first within each slot: sort by score, then (stably) by slot.
    order = torch.argsort(rows[:, 2], descending=True, stable=True)
    order = order[torch.argsort(slot[order], stable=True)]
    rank, _ = ranks_in_groups(slot[order], keys.numel() * num_joints)
    first = order[rank == 0]
    joints = ev.keypoints.new_zeros(keys.numel() * num_joints, 3)
    joints[slot[first]] = rows[first]
    joints = joints.view(keys.numel(), num_joints, 3)
    view = torch.div(keys, max(num_groups, 1), rounding_mode="floor")
    centre = joints[:, get_skeleton(ev.joints).index("hip_centre")].clone()
    if ev.centre_group is not None and ev.centre_group.numel() and keys.numel():
        ok = ev.centre_group >= 0
        ckey = ev.centre_view[ok] * num_groups + ev.centre_group[ok]
        where = torch.searchsorted(keys, ckey).clamp_max(keys.numel() - 1)
        known = keys[where] == ckey  # a centre of a person with no keypoint is left out
        centre[where[known]] = ev.centres[ok][known].to(centre.dtype)
    of_keypoint = torch.full_like(ev.keypoint_group, -1)
    of_keypoint[grouped] = person
    return _People(joints, view, centre, of_keypoint)


def _centre_clusters(people: _People, cams, inlier_mm: float) -> Tensor:
    """3D centres ``[Q, 3]`` (mm) supported by the parsed 2D people's centres, best first.

    Every pair of 2D centres in two views is a hypothesis (the midpoint of their rays),
    supported by the views whose best 2D centre lies within ``inlier_mm`` of its projection
    (each by its score times ``1 - distance / inlier_mm``, the distance measured in mm at
    the point's depth). The best supported hypothesis is refitted on its inliers (a
    score-weighted DLT) and its 2D centres are claimed; the hypotheses are scored again
    without them, until none has two views left: a 2D centre belongs to one 3D centre.
    """
    dtype = cams.dtype
    num_views = int(cams.K.shape[0])
    focal = cams.K[:, 0, 0].to(dtype)
    index = torch.nonzero(people.centre[:, 2] > 0).flatten()
    pix = people.centre[index].to(dtype)  # [n, 3]
    view = people.view[index]
    a, b = torch.triu_indices(index.numel(), index.numel(), offset=1)
    other = view[a] != view[b]
    a, b = a[other], b[other]
    if a.numel() == 0:
        return pix.new_zeros(0, 3)
    rays = _rays(pix[:, None, :2], cams[view])  # [n, 1, 3] each
    origin, direction = rays.origin[:, 0], rays.direction[:, 0]
    hyp = triangulate_midpoint(origin[a], direction[a], origin[b], direction[b]).point
    ok = torch.isfinite(hyp).all(-1)
    points = torch.where(ok[:, None], hyp, 0.0)
    proj, depth = project(points, cams, return_depth=True)  # [V, H, 2], [V, H]
    d = (proj[view].transpose(0, 1) - pix[None, :, :2]).norm(dim=-1)  # [H, n]
    d = d * depth[view].T / focal[view][None]
    inlier = (d < inlier_mm) & (depth[view].T > 0) & ok[:, None]
    gain = (1 - d / inlier_mm).clamp_min(0) * pix[None, :, 2] * inlier  # [H, n]
    free = torch.ones(index.numel(), dtype=torch.bool)
    alive = ok.clone()
    members = []  # per found centre, its 2D centres [n] bool
    while bool(alive.any()):
        g = gain * free[None]
        best_gain = g.new_zeros(g.shape[0], num_views).scatter_reduce(
            1, view[None].expand(g.shape[0], -1), g, "amax"
        )  # [H, V]
        views = (best_gain > 0).sum(-1)
        score = torch.where(alive & (views >= 2), best_gain.sum(-1), 0.0)
        h = int(score.argmax())
        if not score[h] > 0:
            break
        chosen = (g[h] > 0) & (g[h] >= best_gain[h][view])  # the best 2D centre per view
        members.append(chosen)
        free &= ~chosen
        alive &= free[a] & free[b]
        alive[h] = False
    if not members:
        return pix.new_zeros(0, 3)
    member = torch.stack(members, 1)  # [n, Q]
    fit_px = pix.new_zeros(num_views, member.shape[1], 2)
    fit_w = pix.new_zeros(num_views, member.shape[1])
    n, q = torch.nonzero(member, as_tuple=True)
    fit_px[view[n], q] = pix[n, :2]
    fit_w[view[n], q] = pix[n, 2]
    refit = _triangulate(fit_px, cams, weights=fit_w, mask=fit_w > 0)
    good = refit.valid & torch.isfinite(refit.points).all(-1)
    return refit.points[good]


def _assign_people(cost: Tensor, view: Tensor, num_views: int, gate: float) -> Tensor:
    """Greedy exclusive matching of 3D people to 2D people, cheapest first.

    ``cost [P, N]`` (inf: no match), ``view [N]`` the 2D people's views. Each 2D person goes
    to at most one 3D person, each 3D person takes at most one 2D person per view, and only
    pairs cheaper than ``gate``. Returns ``[P, V]``: the 2D person per view, ``-1`` none.
    """
    num_people = cost.shape[0]
    chosen = torch.full((num_people, num_views), -1, dtype=torch.long)
    p, n = torch.nonzero(cost < gate, as_tuple=True)
    order = torch.argsort(cost[p, n], stable=True)
    taken = set()
    views = view.tolist()
    table = chosen.tolist()
    for i in order.tolist():
        a, b = int(p[i]), int(n[i])
        if b in taken or table[a][views[b]] >= 0:
            continue
        table[a][views[b]] = b
        taken.add(b)
    return torch.as_tensor(table, dtype=torch.long).view(num_people, num_views)


def _single_view_rays(obs: Tensor, chosen: Tensor, cams, poses: Tensor) -> Tensor:
    """``[P, J, 2, 3]``: for each joint of ``poses [P, J, 3]`` (mm) not triangulated (NaN)
    that a chosen 2D person has (``chosen [P, V]`` into ``obs [N, J, 3]``, see the
    triangulation estimator's ``_triangulate_people``), the world ray (origin mm, unit
    direction) of its pixel in the view where it scores highest; NaN elsewhere. A joint
    that only one view sees cannot be triangulated, but it lies on that ray."""
    num_people, num_views = chosen.shape
    num_joints = obs.shape[1]
    rays = torch.full((num_people, num_joints, 2, 3), float("nan"), dtype=poses.dtype)
    if num_people == 0:
        return rays
    has = chosen >= 0
    table = obs.new_zeros(num_views, num_people, num_joints, 3)
    table[has.T] = obs[chosen.T[has.T]]
    score, view = table[..., 2].max(0)  # [P, J]
    wanted = (score > 0) & ~torch.isfinite(poses).all(-1)
    if not wanted.any():
        return rays
    p, j = torch.nonzero(wanted, as_tuple=True)
    v = view[p, j]
    line = _rays(table[v, p, j, :2][:, None, :].to(poses.dtype), cams[v])
    rays[p, j, 0], rays[p, j, 1] = line.origin[:, 0], line.direction[:, 0]
    return rays
