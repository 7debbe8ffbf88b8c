"""Triangulation: confidence-weighted N-view DLT, the two-ray midpoint, a robust variant
that discards outlier views, and the reprojection error.

Shapes: observations ``pixels [..., V, N, 2]`` (``V`` views, ``N`` points, any leading batch
``...``), cameras with batch shape ``[V]`` (a rig's ``rig.cameras``) or any shape that
broadcasts with ``[..., V]`` (e.g. ``[T, V]``: a rig per frame). Pixels are the observed,
distorted ones; every function undistorts them first. World coordinates are in mm.

Unusable observations never crash a call: a view counts for a point only where its pixels
are finite, its ``mask`` is ``True`` and its ``weight`` is ``> 0``. A point with fewer than
two usable views comes back as NaN, with ``valid = False``.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from mvgnn.geometry.camera import Camera
from mvgnn.geometry.projection import DEFAULT_UNDISTORT_ITERATIONS, project, undistort_points

__all__ = [
    "MidpointTriangulation",
    "RobustTriangulation",
    "Triangulation",
    "reprojection_error",
    "triangulate",
    "triangulate_midpoint",
    "triangulate_robust",
]

_TINY = 1e-30


class Triangulation(NamedTuple):
    """``points [..., N, 3]`` (mm; NaN where not valid) and ``valid [..., N]`` (bool: at
    least two usable views)."""

    points: Tensor
    valid: Tensor


class MidpointTriangulation(NamedTuple):
    """``point [..., 3]``: midpoint of the closest points of two rays (mm); ``gap [...]``:
    their distance (mm), 0 when the rays meet."""

    point: Tensor
    gap: Tensor


class RobustTriangulation(NamedTuple):
    """``points [..., N, 3]`` (mm, NaN where not valid), ``inliers [..., V, N]`` (bool: the
    views used), ``errors [..., V, N]`` (px: reprojection error of the returned point in
    every view, inlier or not) and ``valid [..., N]``."""

    points: Tensor
    inliers: Tensor
    errors: Tensor
    valid: Tensor


def _check_inputs(pixels, cameras: Camera, weights, mask, func: str):
    """Validated tensors: pixels, usable-view mask ``[..., V, N]`` and weights (or None)."""
    pixels = torch.as_tensor(pixels, device=cameras.device)
    if pixels.dim() < 3 or pixels.shape[-1] != 2:
        raise ValueError(f"{func}: pixels has shape {tuple(pixels.shape)}, expected [..., V, N, 2]")
    if len(cameras.batch_shape) == 0:
        raise ValueError(
            f"{func}: cameras is a single camera; expected a view axis (e.g. rig.cameras, [V])"
        )
    view_shape = pixels.shape[:-2]  # [..., V]
    try:
        torch.broadcast_shapes(cameras.batch_shape, view_shape)
    except RuntimeError:
        raise ValueError(
            f"{func}: cameras batch shape {tuple(cameras.batch_shape)} does not broadcast with "
            f"pixels {tuple(pixels.shape)} (expected [V] or [..., V] against [..., V, N, 2])"
        ) from None
    usable = torch.isfinite(pixels).all(dim=-1)  # [..., V, N]
    if mask is not None:
        mask = torch.as_tensor(mask, device=pixels.device)
        if mask.dtype != torch.bool:
            raise ValueError(f"{func}: mask has dtype {mask.dtype}, expected torch.bool")
    if weights is not None:
        weights = torch.as_tensor(weights, device=pixels.device)
    for name, value in (("mask", mask), ("weights", weights)):
        if value is not None:
            try:
                torch.broadcast_shapes(value.shape, usable.shape)
            except RuntimeError:
                raise ValueError(
                    f"{func}: {name} has shape {tuple(value.shape)}, expected [..., V, N] = "
                    f"{tuple(usable.shape)}"
                ) from None
    if mask is not None:
        usable = usable & mask
    if weights is not None:
        usable = usable & (weights > 0)  # NaN weights compare False: unusable.
    return pixels, usable, weights


def _views_axis_inserted(cameras: Camera) -> Camera:
    """The camera with a new axis before its view axis: ``[..., V]`` -> ``[..., 1, V]``."""
    return Camera(
        K=cameras.K.unsqueeze(-4),
        R=cameras.R.unsqueeze(-4),
        t=cameras.t.unsqueeze(-3),
        dist=cameras.dist.unsqueeze(-3),
        image_size=cameras.image_size.unsqueeze(-3),
        name=cameras.name,
    )


def _dlt(
    normalized: Tensor, extrinsic: Tensor, centres: Tensor, weights: Tensor | None, usable: Tensor
) -> Triangulation:
    """Weighted DLT on undistorted normalised coordinates ``[..., V, N, 2]``.

    ``extrinsic [..., V, 3, 4]`` = ``[R | t]``, ``centres [..., V, 3]`` (mm).
    """
    # Condition the system per point: world X = c + s X', with c the mean centre of the
    # views that point uses and s their mean distance to it, so that the four columns of the
    # equations have similar magnitudes (in raw mm the last is ~1000x the others, which
    # float32 cannot afford). Only the used views enter, so a dropped view changes nothing.
    used = usable.to(centres.dtype)  # [..., V, N]
    count = used.sum(dim=-2).clamp_min(1.0)  # [..., N]
    centres = centres.unsqueeze(-2)  # [..., V, 1, 3]
    c = (used.unsqueeze(-1) * centres).sum(dim=-3) / count.unsqueeze(-1)  # [..., N, 3]
    spread = (centres - c.unsqueeze(-3)).norm(dim=-1)  # [..., V, N]
    s = (used * spread).sum(dim=-2) / count  # [..., N]
    s = torch.where(s > 0, s, torch.ones_like(s))
    R = extrinsic[..., :3].unsqueeze(-3)  # [..., V, 1, 3, 3]
    t = extrinsic[..., 3].unsqueeze(-2)  # [..., V, 1, 3]
    t_cond = t + (R @ c.unsqueeze(-3).unsqueeze(-1)).squeeze(-1)  # [..., V, N, 3]
    scale = s.unsqueeze(-2)[..., None, None]  # [..., 1, N, 1, 1]
    P = torch.cat([R * scale, t_cond.unsqueeze(-1)], dim=-1)  # [..., V, N, 3, 4]
    x, y = normalized[..., 0, None], normalized[..., 1, None]  # [..., V, N, 1]
    rows = torch.stack([x * P[..., 2, :] - P[..., 0, :], y * P[..., 2, :] - P[..., 1, :]], dim=-2)
    # Unit rows weigh every view alike whatever its depth; then the confidence weights.
    rows = rows / rows.norm(dim=-1, keepdim=True).clamp_min(_TINY)
    w = usable.to(rows.dtype)
    if weights is not None:
        w = torch.where(usable, weights.to(rows.dtype), torch.zeros_like(w))
    rows = rows * w[..., None, None]  # [..., V, N, 2, 4]
    A = rows.movedim(-4, -3).flatten(-3, -2)  # [..., N, 2V, 4]
    if A.shape[-2] < 4:  # One view: pad so that the thin SVD still yields 4 right vectors.
        A = torch.cat([A, A.new_zeros((*A.shape[:-2], 4 - A.shape[-2], 4))], dim=-2)
    valid = usable.sum(dim=-2) >= 2  # [..., N]
    valid = torch.broadcast_to(valid, A.shape[:-2])
    # Unsolvable points get a harmless well-conditioned system, so that neither the SVD nor
    # its backward pass sees a degenerate matrix (its NaN gradients would leak otherwise).
    dummy = torch.zeros_like(A)
    dummy[..., :4, :] = torch.diag(torch.arange(1, 5, dtype=A.dtype, device=A.device))
    A = torch.where(valid[..., None, None], A, dummy)
    _, _, Vh = torch.linalg.svd(A, full_matrices=False)
    X_h = Vh[..., -1, :]  # [..., N, 4]
    points = X_h[..., :3] / X_h[..., 3:]
    points = c + s.unsqueeze(-1) * points
    points = torch.where(valid[..., None], points, torch.full_like(points, float("nan")))
    return Triangulation(points, valid)


def triangulate(
    pixels: Tensor,
    cameras: Camera,
    weights: Tensor | None = None,
    mask: Tensor | None = None,
    *,
    iterations: int = DEFAULT_UNDISTORT_ITERATIONS,
) -> Triangulation:
    """Confidence-weighted N-view DLT.

    Each usable view contributes the two equations ``x P3 - P1`` and ``y P3 - P2`` of its
    undistorted normalised coordinates (``P = [R | t]`` in a conditioned world frame), each
    scaled to unit norm and multiplied by the view's weight; the point is the right singular
    vector of the smallest singular value. Differentiable (SVD backward) where the point is
    valid; gradients of invalid points are zero.

    Args:
        pixels: observed pixels ``[..., V, N, 2]``.
        cameras: batch ``[V]`` or broadcastable with ``[..., V]``.
        weights: per-observation confidences ``[..., V, N]`` (default 1).
        mask: ``[..., V, N]`` bool, ``False`` drops an observation.
        iterations: undistortion steps (0 for cameras without distortion).

    Returns:
        :class:`Triangulation` ``(points [..., N, 3] mm, valid [..., N])``.
    """
    pixels, usable, weights = _check_inputs(pixels, cameras, weights, mask, "triangulate")
    safe = torch.where(usable.unsqueeze(-1), pixels, torch.zeros_like(pixels))
    normalized = undistort_points(safe, cameras, iterations=iterations)
    cameras = cameras.to(normalized.dtype)
    return _dlt(normalized, cameras.extrinsic, cameras.center, weights, usable)


def reprojection_error(
    points3d: Tensor, pixels: Tensor, cameras: Camera, *, distort: bool = True
) -> Tensor:
    """Pixel distance between projected points and observations.

    Args:
        points3d: ``[..., N, 3]`` (mm).
        pixels: observed pixels ``[..., V, N, 2]``.
        cameras: batch ``[V]`` (or broadcastable with ``[..., V]``).
        distort: project through the distortion (compare with observed, distorted pixels).

    Returns:
        ``[..., V, N]`` px (NaN where a point or an observation is NaN).
    """
    points3d = torch.as_tensor(points3d)
    if points3d.dim() < 2 or points3d.shape[-1] != 3:
        raise ValueError(
            f"reprojection_error: points3d has shape {tuple(points3d.shape)}, expected [..., N, 3]"
        )
    projected = project(points3d.unsqueeze(-3), cameras, distort=distort)
    return (projected - pixels).norm(dim=-1)


def triangulate_midpoint(
    origin_a: Tensor, direction_a: Tensor, origin_b: Tensor, direction_b: Tensor
) -> MidpointTriangulation:
    """Two-ray triangulation: the midpoint of the shortest segment between two rays.

    Args:
        origin_a, direction_a, origin_b, direction_b: ``[..., 3]`` (broadcast together);
            directions need not be unit (e.g. :func:`~mvgnn.geometry.projection.pixel_rays`).

    Returns:
        :class:`MidpointTriangulation` ``(point [..., 3], gap [...])`` in mm. The lines are
        treated as infinite; parallel rays have no closest pair and give non-finite values.
    """
    w = origin_a - origin_b
    aa = (direction_a * direction_a).sum(-1)
    ab = (direction_a * direction_b).sum(-1)
    bb = (direction_b * direction_b).sum(-1)
    aw = (direction_a * w).sum(-1)
    bw = (direction_b * w).sum(-1)
    denom = aa * bb - ab * ab
    # Parameters of the closest points a + s d_a and b + u d_b (normal equations).
    s = (ab * bw - bb * aw) / denom
    u = (aa * bw - ab * aw) / denom
    closest_a = origin_a + s.unsqueeze(-1) * direction_a
    closest_b = origin_b + u.unsqueeze(-1) * direction_b
    return MidpointTriangulation(
        0.5 * (closest_a + closest_b), (closest_a - closest_b).norm(dim=-1)
    )


def triangulate_robust(
    pixels: Tensor,
    cameras: Camera,
    weights: Tensor | None = None,
    mask: Tensor | None = None,
    *,
    threshold: float = 20.0,
    iterations: int = DEFAULT_UNDISTORT_ITERATIONS,
) -> RobustTriangulation:
    """Triangulation that drops outlier views: exhaustive pair consensus, then a DLT refit.

    For every point, each pair of usable views is a hypothesis (the two-view DLT; all
    ``V (V - 1) / 2`` pairs are tried, so this is RANSAC without the sampling, and
    deterministic). A view is an inlier of a hypothesis when its reprojection error is
    under ``threshold`` px and the point lies in front of it. The hypothesis with the largest
    total inlier weight wins (ties: smallest summed inlier error); the point is the weighted
    DLT of its inliers. This survives any number of outlier views as long as two consistent
    views remain. Points whose best hypothesis has fewer than two inliers are not valid.

    Args:
        pixels, cameras, weights, mask, iterations: as for :func:`triangulate`.
        threshold: inlier reprojection error (px).

    Returns:
        :class:`RobustTriangulation` ``(points [..., N, 3], inliers [..., V, N],
        errors [..., V, N] px of the refitted point in every view, valid [..., N])``.
    """
    pixels, usable, weights = _check_inputs(pixels, cameras, weights, mask, "triangulate_robust")
    safe = torch.where(usable.unsqueeze(-1), pixels, torch.zeros_like(pixels))
    normalized = undistort_points(safe, cameras, iterations=iterations)
    cameras = cameras.to(normalized.dtype)
    num_views = normalized.shape[-3]
    view_ids = torch.arange(num_views, device=pixels.device)
    pairs = torch.combinations(view_ids, 2)  # [Q, 2]
    if pairs.shape[0] == 0:
        inliers = torch.zeros_like(usable)
    else:
        in_pair = (view_ids == pairs[:, :1]) | (view_ids == pairs[:, 1:])  # [Q, V]
        usable_q = usable.unsqueeze(-3) & in_pair[:, :, None]  # [..., Q, V, N]
        cams_q = _views_axis_inserted(cameras)
        weights_q = None if weights is None else weights.unsqueeze(-3)
        hypotheses = _dlt(
            normalized.unsqueeze(-4), cams_q.extrinsic, cams_q.center, weights_q, usable_q
        ).points  # [..., Q, N, 3]
        projected, depth = project(hypotheses.unsqueeze(-3), cams_q, return_depth=True)
        errors_q = (projected - safe.unsqueeze(-4)).norm(dim=-1)  # [..., Q, V, N]
        inliers_q = usable.unsqueeze(-3) & (errors_q < threshold) & (depth > 0)
        view_weight = usable.to(errors_q.dtype)
        if weights is not None:
            view_weight = torch.where(usable, weights.to(errors_q.dtype), view_weight)
        score = (inliers_q * view_weight.unsqueeze(-3)).sum(dim=-2)  # [..., Q, N]
        score = torch.where(inliers_q.sum(dim=-2) >= 2, score, torch.full_like(score, -1.0))
        error_sum = torch.where(inliers_q, errors_q, torch.zeros_like(errors_q)).sum(dim=-2)
        best_score = score.amax(dim=-2, keepdim=True)
        error_key = torch.where(
            score == best_score, error_sum, torch.full_like(error_sum, torch.inf)
        )
        best = error_key.argmin(dim=-2)  # [..., N]
        index = (
            best.unsqueeze(-2).unsqueeze(-2).expand(*inliers_q.shape[:-3], 1, *inliers_q.shape[-2:])
        )
        inliers = inliers_q.gather(-3, index).squeeze(-3)  # [..., V, N]
        inliers = inliers & (best_score.squeeze(-2) >= 0).unsqueeze(-2)
    points, valid = _dlt(normalized, cameras.extrinsic, cameras.center, weights, inliers)
    errors = reprojection_error(points, pixels, cameras)
    return RobustTriangulation(points, inliers, errors, valid)
