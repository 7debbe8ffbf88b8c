"""From matching-edge scores to people: clusters of 2D centre candidates and their 3D centres.

Shared by MMG and its baselines (the paper's "Epi": epipolar scores with a fixed threshold;
"GT": the ground-truth association), so every row of the ablation runs the same clustering
and the same triangulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from mvgnn.geometry import Camera, pixel_rays, project, triangulate, triangulate_midpoint

__all__ = [
    "CentreProposals",
    "cluster_candidates",
    "label_centres_by_ground_truth",
    "symmetric_pair_scores",
    "triangulate_clusters",
]


def symmetric_pair_scores(edge_index: Tensor, scores: Tensor) -> tuple[Tensor, Tensor]:
    """Average the two directions of each edge.

    Args:
        edge_index: ``[2, E]`` directed edges.
        scores: ``[E]``.

    Returns:
        ``pairs [2, M]`` with ``pairs[0] < pairs[1]`` (each unordered pair once) and their
        scores ``[M]``: the mean of both directions, or the one direction present.
    """
    lo = torch.minimum(edge_index[0], edge_index[1])
    hi = torch.maximum(edge_index[0], edge_index[1])
    # One integer key per unordered pair: a 1-D unique is several times cheaper than
    # unique(dim=1), and sorts the pairs the same way (by lo, then hi).
    n = int(hi.max()) + 1 if hi.numel() else 1
    keys, inverse = torch.unique(lo * n + hi, return_inverse=True)
    pairs = torch.stack([keys // n, keys % n])
    total = scores.new_zeros(pairs.shape[1]).index_add_(0, inverse, scores)
    count = scores.new_zeros(pairs.shape[1]).index_add_(0, inverse, torch.ones_like(scores))
    return pairs, total / count


def cluster_candidates(
    pairs: Tensor, scores: Tensor, view_index: Tensor, threshold: float
) -> Tensor:
    """Group candidates into people, at most one candidate per view in a person.

    Greedy agglomeration: pairs above ``threshold`` are taken by decreasing score and join
    their two clusters unless the clusters share a view (so two candidates of one view can
    never be the same person).

    Args:
        pairs: ``[2, M]`` candidate pairs (from :func:`symmetric_pair_scores`).
        scores: ``[M]`` their scores.
        view_index: ``[N]`` the view of each candidate.
        threshold: the minimum score of a pair that may join clusters.

    Returns:
        ``[N]`` long cluster labels ``0..C-1`` (a candidate alone is its own cluster),
        numbered in order of each cluster's first candidate.
    """
    num_nodes = int(view_index.shape[0])
    parent = list(range(num_nodes))
    views = [1 << int(v) for v in view_index.tolist()]  # bit masks of the views in a cluster

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    keep = scores > threshold
    order = torch.argsort(scores[keep], descending=True)
    for a, b in pairs[:, keep][:, order].T.tolist():
        ra, rb = root(a), root(b)
        if ra == rb or views[ra] & views[rb]:
            continue
        parent[rb] = ra
        views[ra] |= views[rb]
    roots = torch.tensor([root(i) for i in range(num_nodes)], dtype=torch.long)
    _, labels = torch.unique(roots, return_inverse=True)
    return labels


@dataclass
class CentreProposals:
    """Coarse 3D person centres of one frame, from matched 2D candidates.

    Attributes:
        centres: ``[M, 3]`` mm (world), one per cluster of >= 2 views.
        scores: ``[M]`` the mean pair score inside each cluster (1 for a pair of GT matches).
        num_views: ``[M]`` long, the views in each cluster.
        members: ``[N]`` long, the proposal of each candidate, ``-1`` for unmatched ones.
        ray_origin, ray_direction: ``[R, 3]``: the rays of the unmatched candidates (mm,
            unit), kept for searches that seed queries along them.
    """

    centres: Tensor
    scores: Tensor
    num_views: Tensor
    members: Tensor
    ray_origin: Tensor
    ray_direction: Tensor


def triangulate_clusters(
    pixel: Tensor,
    view_index: Tensor,
    labels: Tensor,
    cameras: Camera,
    *,
    pair_scores: tuple[Tensor, Tensor] | None = None,
    weights: Tensor | None = None,
) -> CentreProposals:
    """3D centres of clusters of 2D candidates: pairs by ray midpoint, larger by weighted DLT.

    Args:
        pixel: ``[N, 2]`` candidate pixels.
        view_index: ``[N]`` their views (at most one candidate per view in a cluster).
        labels: ``[N]`` cluster labels (:func:`cluster_candidates`).
        cameras: the rig ``[V]``.
        pair_scores: ``(pairs [2, M], scores [M])`` to score each cluster (mean of its
            internal pairs); all ones when omitted.
        weights: ``[N]`` DLT weights (e.g. detection scores); ones when omitted.

    A cluster without a finite centre (its rays coincide) gives no proposal; its candidates
    count as unmatched (their rays are returned). Nearly parallel rays give a finite centre
    that may lie far away or behind a camera: it is kept, as the pose stage can still find
    the person near it (dropping the centres behind a camera cost the Epi chain 0.2 pose mAP
    on synthetic Shelf-rig scenes).
    """
    dtype = cameras.dtype
    pixel = pixel.to(dtype)
    num_views = int(cameras.K.shape[0])
    num_clusters = int(labels.max()) + 1 if labels.numel() else 0
    size = torch.bincount(labels, minlength=num_clusters) if labels.numel() else labels
    cluster_ok = size >= 2
    members = torch.full_like(labels, -1)
    proposal_of = torch.cumsum(cluster_ok.long(), 0) - 1  # cluster -> proposal index
    members[cluster_ok[labels]] = proposal_of[labels[cluster_ok[labels]]]
    num_props = int(cluster_ok.sum())

    # One [V, M] table of the proposals' pixels, masked where a view has no candidate.
    table = pixel.new_zeros(num_views, max(num_props, 1), 2)
    mask = torch.zeros(num_views, max(num_props, 1), dtype=torch.bool)
    wtable = pixel.new_zeros(num_views, max(num_props, 1))
    matched = members >= 0
    table[view_index[matched], members[matched]] = pixel[matched]
    mask[view_index[matched], members[matched]] = True
    w = torch.ones_like(pixel[:, 0]) if weights is None else weights.to(dtype)
    wtable[view_index[matched], members[matched]] = w[matched]
    centres = pixel.new_zeros(num_props, 3)
    views = mask.sum(0)[:num_props]
    if num_props:
        dlt = triangulate(table, cameras, weights=wtable, mask=mask).points[:num_props]
        centres = dlt
        two = torch.nonzero(views == 2).flatten()
        if two.numel():
            # The two views of each such proposal, in view order: [n, 2].
            pair_views = torch.nonzero(mask[:, two].T)[:, 1].view(-1, 2)
            ends = []
            for k in range(2):
                v = pair_views[:, k]
                rays = pixel_rays(table[v, two][:, None, :], cameras[v])  # [n, 1, 3]
                ends.append((rays.origin[:, 0], rays.direction[:, 0]))
            mid = triangulate_midpoint(*ends[0], *ends[1])
            centres = centres.clone()
            centres[two] = mid.point
        # Rays that coincide (two cameras at one place seeing one pixel) meet nowhere: the
        # midpoint is NaN. Such a cluster fixes no depth, so it is no person.
        good = torch.isfinite(centres).all(-1)
        if not good.all():
            renumber = torch.cumsum(good.long(), 0) - 1
            kept = matched & good[members.clamp_min(0)]
            members = torch.where(kept, renumber[members.clamp_min(0)], -1)
            centres, views, num_props = centres[good], views[good], int(good.sum())
            matched = members >= 0

    scores = pixel.new_ones(num_props)
    if pair_scores is not None and num_props:
        pairs, ps = pair_scores
        same = (members[pairs[0]] >= 0) & (members[pairs[0]] == members[pairs[1]])
        idx = members[pairs[0]][same]
        total = pixel.new_zeros(num_props).index_add_(0, idx, ps[same].to(dtype))
        count = pixel.new_zeros(num_props).index_add_(
            0, idx, torch.ones_like(ps[same], dtype=dtype)
        )
        scores = total / count.clamp_min(1)

    lonely = ~matched
    if lonely.any():
        rays = pixel_rays(pixel[lonely][:, None, :], cameras[view_index[lonely]])
        ray_origin, ray_direction = rays.origin[:, 0], rays.direction[:, 0]
    else:
        ray_origin = ray_direction = pixel.new_zeros(0, 3)
    return CentreProposals(centres, scores, views.long(), members, ray_origin, ray_direction)


def label_centres_by_ground_truth(
    centres: Tensor, centre_view: Tensor, roots: Tensor, cameras: Camera, max_px: float = 50.0
) -> Tensor:
    """Ground-truth persons of detected 2D centres: each candidate takes the person whose
    projected root is nearest in its view, within ``max_px`` (at most one candidate per
    person per view, the nearest); the others get ``-1``.

    For real detections, which carry no person labels, so that the "GT" association row and
    matching precision / recall can be scored. ``centres [C, 2+]`` px, ``centre_view [C]``,
    ``roots [P, 3]`` mm. Returns ``[C]`` long.
    """
    labels = torch.full((centres.shape[0],), -1, dtype=torch.long)
    if roots.numel() == 0 or centres.numel() == 0:
        return labels
    projected, depth = project(roots.to(cameras.dtype), cameras, return_depth=True)  # [V, P, 2]
    for v in range(int(cameras.K.shape[0])):
        idx = torch.nonzero(centre_view == v).flatten()
        if idx.numel() == 0:
            continue
        dist = torch.cdist(centres[idx, :2].to(projected.dtype), projected[v])  # [c, P]
        dist[:, depth[v] <= 0] = float("inf")
        dist[:, ~torch.isfinite(projected[v]).all(-1)] = float("inf")
        # Greedy one-to-one by increasing distance.
        order = torch.argsort(dist.flatten())
        used_c, used_p = set(), set()
        for flat in order.tolist():
            c, p = divmod(flat, dist.shape[1])
            if dist[c, p] > max_px:
                break
            if c in used_c or p in used_p:
                continue
            used_c.add(c)
            used_p.add(p)
            labels[idx[c]] = p
    return labels
