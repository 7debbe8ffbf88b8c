"""Where CRG looks: query lattices, the coarse-to-fine search and 3D NMS (paper section 3.3.1).

A *scorer* is any function ``points [Q, 3] (mm, world) -> confidences [Q]`` (in [0, 1], or
``-inf``/0 where a point cannot be judged): a trained CRG or MLP-Baseline bound to one frame,
or in tests a known peaked function of position. Every level of a search scores all queries
of all proposals in **one** call (the query graphs of a level are one batch); only the levels
are a Python loop.

* :func:`coarse_to_fine_search`, the paper: the search space is the union of balls of radius
  ``r0`` around the coarse centres, sampled on a lattice of step ``tau0``; the best query of
  each proposal becomes the centre of the next, smaller ball (``r <- gamma r``,
  ``tau <- gamma' tau``) until the step reaches ``eps``; then 3D NMS and a score threshold.
* Seeds from pairs of rays (:func:`ray_pair_seeds`, an option of the paper's search here,
  not in the paper): where the rays of two 2D centre candidates of different views (those
  the matcher left unmatched, or all of them) pass close to each other, the midpoint is
  scored; the good ones become proposals too, so a person the matcher missed can still be
  found, at one query per seed.
* :func:`weighted_mean_refinement` (an option here, not in the paper): after either search,
  each found centre moves to the confidence-weighted mean of a ball of queries around it,
  a local soft-argmax like VoxelPose's, which averages out the noise of a single best
  query.
* :func:`cube_search`, the official code's variant: one level, a cubic ``8^3`` lattice of
  +-200 mm around each coarse centre, plus coarse proposals found along the rays of the 2D
  centre candidates that matched no other view.

Each proposal's lattice is centred on that proposal (balls that overlap are both sampled
in full: the best point of each proposal is the best of *its* ball), so the query count is
``proposals x points per lattice``, summed over the levels.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from mvgnn.models.search.lattice import ball_lattice, cube_lattice, nms_3d, search_levels

__all__ = [
    "Scorer",
    "SearchResult",
    "coarse_to_fine_search",
    "cube_search",
    "ray_pair_seeds",
    "ray_points",
    "weighted_mean_refinement",
]

#: ``points [Q, 3] (mm) -> confidences [Q]``.
Scorer = Callable[[Tensor], Tensor]


@dataclass
class SearchResult:
    """The refined person centres of one frame.

    Attributes:
        centres: ``[M, 3]`` mm (world), after NMS and the score threshold, best first.
        scores: ``[M]`` their confidences.
        queries: how many 3D points were scored (all levels, all proposals, ray seeds).
    """

    centres: Tensor
    scores: Tensor
    queries: int


def _finish(
    centres: Tensor, scores: Tensor, queries: int, nms_distance: float, score_threshold: float
) -> SearchResult:
    keep = nms_3d(centres, scores, nms_distance)
    keep = keep[scores[keep] >= score_threshold]
    return SearchResult(centres[keep], scores[keep], int(queries))


def _check_points(points: Tensor, name: str, func: str) -> Tensor:
    points = torch.as_tensor(points)
    if points.dim() != 2 or points.shape[-1] != 3:
        raise ValueError(f"{func}: {name} has shape {tuple(points.shape)}, expected [P, 3] (mm)")
    return points


def _score(scorer: Scorer, points: Tensor, func: str) -> Tensor:
    scores = scorer(points)
    if scores.shape != points.shape[:1]:
        raise ValueError(
            f"{func}: the scorer returned shape {tuple(scores.shape)} for {points.shape[0]} "
            "points, expected [Q]"
        )
    return scores


def _refine(
    scorer: Scorer, centres: Tensor, offsets: Tensor, func: str, extra: Tensor | None = None
) -> tuple[Tensor, Tensor, Tensor | None]:
    """One level: the best of ``centres [P, 1, 3] + offsets [1, L, 3]`` per proposal, and the
    scores of the ``extra [S, 3]`` points scored in the same call (None without them)."""
    p, lattice = centres.shape[0], offsets.shape[0]
    queries = (centres[:, None, :] + offsets.to(centres)[None]).reshape(-1, 3)
    if extra is None:
        scores, extra_scores = _score(scorer, queries, func), None
    else:
        scores = _score(scorer, torch.cat([queries, extra.to(queries)]), func)
        scores, extra_scores = scores[: p * lattice], scores[p * lattice :]
    best_score, best = scores.reshape(p, lattice).max(dim=1)
    return queries.reshape(p, lattice, 3)[torch.arange(p), best], best_score, extra_scores


def coarse_to_fine_search(
    scorer: Scorer,
    proposals: Tensor,
    *,
    r0: float = 300.0,
    tau0: float = 200.0,
    radius_factor: float = 0.6,
    step_factor: float = 0.25,
    eps: float = 50.0,
    nms_distance: float = 300.0,
    score_threshold: float = 0.5,
    seeds: Tensor | None = None,
    seed_threshold: float = 0.3,
    refine_seeds: bool = True,
) -> SearchResult:
    """The paper's search (section 3.3.1) around coarse centres ``proposals [P, 3]`` (mm).

    Level ``t`` scores the :func:`ball_lattice` of ``(r_t, tau_t)`` (:func:`search_levels`)
    around each proposal's current centre, all proposals in one scorer call, and moves each
    centre to its best query. The refined centres then go through :func:`nms_3d`
    (``nms_distance``, mm) and ``score >= score_threshold``.

    With the paper's values a proposal costs 19 + 179 = 198 queries (the lattice points of
    the balls of 300 mm at step 200 and of 180 mm at step 50).

    ``seeds [S, 3]`` (mm, best first, e.g. :func:`ray_pair_seeds`) can add proposals: those
    farther than ``r0`` from every proposal (whose ball covers the others), thinned to one
    within ``nms_distance / 2`` (the first kept), are scored (one query each, one call); the
    ones scoring ``>= seed_threshold``, after :func:`nms_3d`, become proposals too. With
    ``refine_seeds=False`` the seeds are scored in the first level's call instead and the
    ones kept join the result where they are, with their own score (one scorer call and the
    levels of every kept seed fewer: a follow-up such as
    :func:`weighted_mean_refinement` moves them).
    """
    func = "coarse_to_fine_search"
    centres = _check_points(proposals, "proposals", func)
    levels = search_levels(r0, tau0, radius_factor, step_factor, eps)
    queries = 0
    pending = kept = None  # seeds scored with the first level (refine_seeds=False), kept ones
    if seeds is not None and seeds.shape[0] > 0:
        seeds = _check_points(seeds, "seeds", func).to(centres)
        if centres.shape[0]:
            seeds = seeds[torch.cdist(seeds, centres).min(dim=1).values > r0]
        rank = -torch.arange(seeds.shape[0], dtype=seeds.dtype, device=seeds.device)
        seeds = seeds[torch.sort(nms_3d(seeds, rank, nms_distance / 2)).values]
        if seeds.shape[0] and not refine_seeds:
            pending = seeds
        elif seeds.shape[0]:
            seed_scores = _score(scorer, seeds, func)
            queries += seeds.shape[0]
            centres = torch.cat(
                [centres, _kept_seeds(seeds, seed_scores, seed_threshold, nms_distance)[0]]
            )
    scores = centres.new_zeros(centres.shape[0])
    if centres.shape[0] == 0 and pending is None:
        return SearchResult(centres.reshape(0, 3), scores, queries)
    for radius, step in levels:
        if centres.shape[0] == 0 and pending is None:
            break  # only seeds, none kept
        offsets = ball_lattice(radius, step, dtype=centres.dtype, device=centres.device)
        queries += centres.shape[0] * offsets.shape[0]
        centres, scores, seed_scores = _refine(scorer, centres, offsets, func, extra=pending)
        if pending is not None:
            queries += pending.shape[0]
            kept = _kept_seeds(pending, seed_scores, seed_threshold, nms_distance)
            pending = None
    if kept is not None:
        centres = torch.cat([centres, kept[0]])
        scores = torch.cat([scores, kept[1].to(scores)])
    return _finish(centres, scores, queries, nms_distance, score_threshold)


def _kept_seeds(
    seeds: Tensor, scores: Tensor, threshold: float, nms_distance: float
) -> tuple[Tensor, Tensor]:
    """The seeds scoring ``>= threshold``, after :func:`nms_3d`, and their scores."""
    good = scores >= threshold
    seeds, scores = seeds[good], scores[good]
    keep = nms_3d(seeds, scores, nms_distance)
    return seeds[keep], scores[keep]


def _check_rays(origins: Tensor, directions: Tensor, func: str) -> tuple[Tensor, Tensor]:
    """``[R, 3]`` ray origins and directions, checked and in one dtype."""
    origins = _check_points(origins, "ray origins", func)
    directions = _check_points(directions, "ray directions", func).to(origins)
    if origins.shape != directions.shape:
        raise ValueError(
            f"{func}: ray origins {tuple(origins.shape)} and directions "
            f"{tuple(directions.shape)} differ in shape"
        )
    return origins, directions


def ray_pair_seeds(
    origins: Tensor,
    directions: Tensor,
    space_center: Tensor | Sequence[float],
    space_size: Tensor | Sequence[float],
    max_gap: float = 200.0,
) -> Tensor:
    """Where two rays from different cameras nearly meet: seeds ``[S, 3]`` (mm).

    For every pair of rays ``origins/directions [R, 3]`` (mm, world; unit directions) whose
    origins differ (two candidates of one view never see one person), the midpoint of their
    closest approach, kept where the two closest points are less than ``max_gap`` (mm) apart,
    in front of both cameras and inside the capture box (``space_center``, ``space_size``:
    centre and full extent). Parallel rays give nothing. Ordered by that gap, the nearest
    meeting first.
    """
    func = "ray_pair_seeds"
    origins, directions = _check_rays(origins, directions, func)
    i, j = torch.triu_indices(origins.shape[0], origins.shape[0], 1, device=origins.device)
    other_camera = (origins[i] - origins[j]).norm(dim=-1) > 1e-6
    i, j = i[other_camera], j[other_camera]
    # Closest points o_i + t d_i and o_j + u d_j of two lines (least squares in t, u).
    w = origins[i] - origins[j]
    b = (directions[i] * directions[j]).sum(-1)
    di, dj = (directions[i] * w).sum(-1), (directions[j] * w).sum(-1)
    det = 1.0 - b * b  # unit directions: a = c = 1
    parallel = det <= 1e-9
    det = torch.where(parallel, torch.ones_like(det), det)
    t, u = (b * dj - di) / det, (dj - b * di) / det
    p = origins[i] + t[:, None] * directions[i]
    q = origins[j] + u[:, None] * directions[j]
    mid, gap = (p + q) / 2, (p - q).norm(dim=-1)
    center = torch.as_tensor(space_center, dtype=origins.dtype, device=origins.device)
    half = torch.as_tensor(space_size, dtype=origins.dtype, device=origins.device) / 2
    keep = (
        ~parallel & (t > 0) & (u > 0) & (gap < max_gap) & ((mid - center).abs() <= half).all(dim=-1)
    )
    return mid[keep][torch.sort(gap[keep], stable=True).indices]


def ray_points(
    origins: Tensor,
    directions: Tensor,
    space_center: Tensor | Sequence[float],
    space_size: Tensor | Sequence[float],
    step: float = 200.0,
) -> tuple[Tensor, Tensor]:
    """Points every ``step`` mm along each ray inside the capture box.

    Args:
        origins: ``[R, 3]`` ray origins (mm, world; a camera centre).
        directions: ``[R, 3]`` unit directions.
        space_center, space_size: the capture box ``[3]`` (mm): centre and full extent.
        step: spacing along the ray (mm).

    Returns:
        ``points [N, 3]`` and ``ray [N]`` (long): the ray each point lies on. The points of a
        ray run from where it enters the box (or its origin, if that lies inside) to where it
        leaves it, the first half a step in; a ray that misses the box gives none.
    """
    func = "ray_points"
    origins, directions = _check_rays(origins, directions, func)
    if step <= 0:
        raise ValueError(f"{func}: step must be > 0 mm, got {step}")
    center = torch.as_tensor(space_center, dtype=origins.dtype, device=origins.device)
    half = torch.as_tensor(space_size, dtype=origins.dtype, device=origins.device) / 2
    # Slab method: the parameter interval of each axis' slab, intersected.
    with torch.no_grad():
        inv = 1.0 / directions  # +-inf on an axis-parallel ray: its slab is all or nothing
        t1 = (center - half - origins) * inv
        t2 = (center + half - origins) * inv
        near = torch.minimum(t1, t2).nan_to_num(nan=-math.inf).amax(-1).clamp_min(0.0)
        far = torch.maximum(t1, t2).nan_to_num(nan=math.inf).amin(-1)
    length = (far - near).clamp_min(0.0)
    counts = torch.where(far > near, torch.floor(length / step + 0.5), 0).long()  # [R]
    ray = torch.repeat_interleave(torch.arange(origins.shape[0], device=origins.device), counts)
    first = torch.cumsum(counts, 0) - counts
    k = torch.arange(ray.numel(), device=origins.device) - first[ray]
    t = near[ray] + (k.to(origins.dtype) + 0.5) * step
    return origins[ray] + t[:, None] * directions[ray], ray


def cube_search(
    scorer: Scorer,
    proposals: Tensor,
    *,
    half_width: float = 200.0,
    points_per_axis: int = 8,
    ray_origins: Tensor | None = None,
    ray_directions: Tensor | None = None,
    space_center: Tensor | Sequence[float] = (0.0, 0.0, 1000.0),
    space_size: Tensor | Sequence[float] = (8000.0, 8000.0, 2000.0),
    ray_step: float = 200.0,
    nms_distance: float = 300.0,
    score_threshold: float = 0.5,
) -> SearchResult:
    """The official code's variant: one level of a :func:`cube_lattice` per proposal.

    Coarse proposals are ``proposals [P, 3]`` plus, when rays are given (the unmatched 2D
    centre candidates: ``ray_origins``/``ray_directions [R, 3]``), the best of the
    :func:`ray_points` of each ray (one scorer call for all rays). Every proposal then moves
    to the best point of its cube (one scorer call), and the result goes through
    :func:`nms_3d` and the score threshold. A ray whose points all fall outside every view
    (score ``-inf``) seeds nothing.
    """
    func = "cube_search"
    centres = _check_points(proposals, "proposals", func)
    queries = 0
    if ray_origins is not None and ray_directions is not None and ray_origins.shape[0] > 0:
        points, ray = ray_points(
            ray_origins.to(centres),
            ray_directions.to(centres),
            space_center,
            space_size,
            ray_step,
        )
        if points.shape[0] > 0:
            scores = _score(scorer, points, func)
            queries += points.shape[0]
            best = torch.full((ray_origins.shape[0],), -math.inf, dtype=scores.dtype)
            best = best.to(scores.device).scatter_reduce(0, ray, scores, "amax")
            hit = (scores == best[ray]) & torch.isfinite(scores)
            # The first best point of each ray (ties: nearest to the camera).
            index = torch.full_like(best, points.shape[0], dtype=torch.long)
            where = torch.arange(points.shape[0], device=points.device)
            index = index.scatter_reduce(0, ray[hit], where[hit], "amin")
            seeds = points[index[index < points.shape[0]]]
            centres = torch.cat([centres, seeds.to(centres)])
    if centres.shape[0] == 0:
        return SearchResult(centres.reshape(0, 3), centres.new_zeros(0), queries)
    offsets = cube_lattice(half_width, points_per_axis, dtype=centres.dtype, device=centres.device)
    centres, scores, _ = _refine(scorer, centres, offsets, func)
    queries += centres.shape[0] * offsets.shape[0]
    return _finish(centres, scores, queries, nms_distance, score_threshold)


def weighted_mean_refinement(
    scorer: Scorer,
    result: SearchResult,
    radius: float = 250.0,
    step: float = 100.0,
    power: float = 3.0,
    *,
    nms_distance: float = 300.0,
    score_threshold: float = 0.0,
) -> SearchResult:
    """Each centre of ``result`` moved to the mean of the :func:`ball_lattice` ``(radius,
    step)`` (mm) around it, weighted by ``confidence ** power`` (all centres' balls in one
    scorer call); then :func:`nms_3d` (``nms_distance``) and ``score >= score_threshold``.

    A search keeps its best single query, whose confidence is the network's at one point;
    the weighted mean of the ball reads the confidence's whole local bump (a soft-argmax:
    ``power`` between the plain mean, 1, and the argmax, infinity). A centre's score becomes
    the best of its search score and its ball's, so a centre the search found below the
    threshold can pass it here (CRG hands over its centres down to half its threshold). A
    centre whose ball scores 0 everywhere stays where it is.
    """
    func = "weighted_mean_refinement"
    if not (radius > 0 and step > 0 and power > 0):
        raise ValueError(
            f"{func}: need radius, step > 0 mm and power > 0, got {radius}, {step}, {power}"
        )
    centres = _check_points(result.centres, "centres", func)
    if centres.shape[0] == 0:
        return result
    ball = ball_lattice(radius, step, dtype=centres.dtype, device=centres.device)
    points = centres[:, None, :] + ball[None]  # [M, L, 3]
    confidence = _score(scorer, points.reshape(-1, 3), func).reshape(points.shape[:2])
    weights = confidence.to(points.dtype).clamp(min=0) ** power
    total = weights.sum(dim=1, keepdim=True)
    mean = (weights[..., None] * points).sum(dim=1) / total.clamp_min(torch.finfo(total.dtype).tiny)
    moved = torch.where(total > 0, mean, centres)
    scores = torch.maximum(result.scores, confidence.max(dim=1).values.to(result.scores))
    queries = result.queries + points.shape[0] * points.shape[1]
    return _finish(moved, scores, queries, nms_distance, score_threshold)
