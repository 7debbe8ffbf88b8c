"""Two-view epipolar geometry: essential and fundamental matrices, epipolar lines and the
point-to-epipolar-line distance between candidate correspondences.

Conventions: for a point seen at ``x_a`` in view ``a`` and ``x_b`` in view ``b`` (homogeneous,
undistorted), ``x_b^T F x_a = 0``; ``F x_a`` is the epipolar line of ``x_a`` in image ``b`` and
``F^T x_b`` that of ``x_b`` in image ``a``. ``F`` and ``E`` describe the pinhole part only:
lens distortion bends epipolar lines, so :func:`epipolar_distance` undistorts its points
first (:func:`~mvgnn.geometry.projection.undistort_points`); callers of the lower-level
functions must pass undistorted points themselves.

Cameras broadcast as in :mod:`mvgnn.geometry.projection`: ``cam_a`` with batch shape ``Ba``
and ``cam_b`` with ``Bb`` give matrices ``[*broadcast(Ba, Bb), 3, 3]``; points ``[*P, N, 2]``
line their dimensions before ``N`` up with the cameras'.
"""

from __future__ import annotations

import torch
from torch import Tensor

from mvgnn.geometry.camera import Camera
from mvgnn.geometry.projection import DEFAULT_UNDISTORT_ITERATIONS, undistort_points

__all__ = [
    "epipolar_distance",
    "epipolar_lines",
    "essential_matrix",
    "fundamental_matrix",
    "point_line_distance",
]

# Guards divisions by a norm; far below any meaningful value in px, mm or normalised units.
_TINY = 1e-30


def _skew(v: Tensor) -> Tensor:
    """``[*, 3]`` -> the cross-product matrix ``[*, 3, 3]`` with ``skew(v) w = v x w``."""
    zero = torch.zeros_like(v[..., 0])
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return torch.stack(
        [
            torch.stack([zero, -z, y], dim=-1),
            torch.stack([z, zero, -x], dim=-1),
            torch.stack([-y, x, zero], dim=-1),
        ],
        dim=-2,
    )


def _unit_frobenius(matrix: Tensor) -> Tensor:
    norm = matrix.flatten(-2).norm(dim=-1)[..., None, None]
    return matrix / norm.clamp_min(_TINY)


def _common_dtype(cam_a: Camera, cam_b: Camera) -> tuple[Camera, Camera]:
    dtype = torch.promote_types(cam_a.dtype, cam_b.dtype)
    return cam_a.to(dtype), cam_b.to(dtype)


def essential_matrix(cam_a: Camera, cam_b: Camera) -> Tensor:
    """``E = [t_ab]_x R_ab`` ``[*broadcast(Ba, Bb), 3, 3]``, scaled to unit Frobenius norm.

    ``R_ab = R_b R_a^T`` and ``t_ab = t_b - R_ab t_a`` take camera ``a``'s frame to ``b``'s;
    ``x_b^T E x_a = 0`` for undistorted *normalised* coordinates (``K^-1`` applied).
    Cameras with the same centre have no epipolar geometry (``E = 0``).
    """
    cam_a, cam_b = _common_dtype(cam_a, cam_b)
    R_ab = cam_b.R @ cam_a.R.transpose(-1, -2)
    t_ab = cam_b.t - (R_ab @ cam_a.t.unsqueeze(-1)).squeeze(-1)
    return _unit_frobenius(_skew(t_ab) @ R_ab)


def fundamental_matrix(cam_a: Camera, cam_b: Camera) -> Tensor:
    """``F = K_b^-T E K_a^-1`` ``[*broadcast(Ba, Bb), 3, 3]``, scaled to unit Frobenius norm.

    ``x_b^T F x_a = 0`` for undistorted *pixels* of one world point: the pinhole part only;
    undistort observed pixels first (``undistort_points(..., return_pixels=True)``).
    """
    cam_a, cam_b = _common_dtype(cam_a, cam_b)
    E = essential_matrix(cam_a, cam_b)
    F = torch.linalg.inv(cam_b.K).transpose(-1, -2) @ E @ torch.linalg.inv(cam_a.K)
    return _unit_frobenius(F)


def _homogeneous(points: Tensor) -> Tensor:
    return torch.cat([points, torch.ones_like(points[..., :1])], dim=-1)


def _check_points(points: Tensor, name: str, func: str) -> None:
    if points.dim() < 2 or points.shape[-1] != 2:
        raise ValueError(f"{func}: {name} has shape {tuple(points.shape)}, expected [..., N, 2]")


def epipolar_lines(points: Tensor, F: Tensor) -> Tensor:
    """Epipolar lines ``F x`` of points ``[*, N, 2]`` in the other image, ``[*, N, 3]``.

    A line ``(a, b, c)`` holds the pixels with ``a u + b v + c = 0``; it is scaled so that
    ``a^2 + b^2 = 1`` (then ``a u + b v + c`` is the signed distance). For lines in image
    ``a`` of points in image ``b`` pass ``F.transpose(-1, -2)``.
    """
    _check_points(points, "points", "epipolar_lines")
    lines = _homogeneous(points) @ F.transpose(-1, -2)
    return lines / lines[..., :2].norm(dim=-1, keepdim=True).clamp_min(_TINY)


def point_line_distance(points: Tensor, lines: Tensor) -> Tensor:
    """Unsigned distance of points ``[*, N, 2]`` to lines ``[*, N, 3]`` (any scale): ``[*, N]``.

    ``|a u + b v + c| / sqrt(a^2 + b^2)``, in the units of the points.
    """
    _check_points(points, "points", "point_line_distance")
    if lines.shape[-1] != 3:
        raise ValueError(
            f"point_line_distance: lines has shape {tuple(lines.shape)}, expected [..., N, 3]"
        )
    residual = (_homogeneous(points) * lines).sum(dim=-1)
    return residual.abs() / lines[..., :2].norm(dim=-1).clamp_min(_TINY)


def _distance_from_matrix(
    x_a: Tensor, x_b: Tensor, M: Tensor, *, symmetric: bool, pairwise: bool
) -> Tensor:
    """Distances between undistorted ``x_a [*, Na, 2]`` and ``x_b [*, Nb, 2]`` under ``M``."""
    lines_in_b = _homogeneous(x_a) @ M.transpose(-1, -2)  # M x_a, [*, Na, 3]
    hom_b = _homogeneous(x_b)
    if pairwise:
        residual = lines_in_b @ hom_b.transpose(-1, -2)  # x_b^T M x_a, [*, Na, Nb]
        norm_in_b = lines_in_b[..., :2].norm(dim=-1).unsqueeze(-1)
    else:
        residual = (lines_in_b * hom_b).sum(dim=-1)  # [*, N]
        norm_in_b = lines_in_b[..., :2].norm(dim=-1)
    # Distance of x_b to the epipolar line of x_a, in image b.
    dist_in_b = residual.abs() / norm_in_b.clamp_min(_TINY)
    if not symmetric:
        return dist_in_b
    lines_in_a = hom_b @ M  # M^T x_b, [*, Nb, 3]
    norm_in_a = lines_in_a[..., :2].norm(dim=-1)
    if pairwise:
        norm_in_a = norm_in_a.unsqueeze(-2)
    dist_in_a = residual.abs() / norm_in_a.clamp_min(_TINY)
    return 0.5 * (dist_in_a + dist_in_b)


def epipolar_distance_from_matrix(
    x_a: Tensor, x_b: Tensor, M: Tensor, *, symmetric: bool = True, pairwise: bool = False
) -> Tensor:
    """:func:`epipolar_distance` for points already undistorted, under a given matrix.

    Args:
        x_a, x_b: undistorted points ``[*, Na, 2]``, ``[*, Nb, 2]``: normalised coordinates
            with ``M = E`` (:func:`essential_matrix`), or pixels with ``M = F``.
        M: ``[*, 3, 3]`` with ``x_b^T M x_a = 0`` for correspondences.
        symmetric, pairwise: as in :func:`epipolar_distance`.

    Lets a caller undistort each view once and score many pairs in one call (MMG's graph).
    """
    _check_points(x_a, "x_a", "epipolar_distance_from_matrix")
    _check_points(x_b, "x_b", "epipolar_distance_from_matrix")
    return _distance_from_matrix(x_a, x_b, M, symmetric=symmetric, pairwise=pairwise)


def epipolar_distance(
    x_a: Tensor,
    x_b: Tensor,
    cam_a: Camera,
    cam_b: Camera,
    *,
    symmetric: bool = True,
    normalized: bool = False,
    pairwise: bool = False,
    iterations: int = DEFAULT_UNDISTORT_ITERATIONS,
) -> Tensor:
    """Point-to-epipolar-line distance between observations in two views.

    Args:
        x_a: observed (distorted) pixels in view ``a``, ``[*P, Na, 2]``.
        x_b: observed pixels in view ``b``, ``[*P, Nb, 2]`` (``Nb == Na`` unless pairwise).
        cam_a, cam_b: the two cameras (batch shapes broadcast with ``P``).
        symmetric: ``True``: the **mean** of the two one-way distances (``x_b`` to the line
            of ``x_a`` in image ``b``, and ``x_a`` to the line of ``x_b`` in image ``a``);
            ``False``: only the distance in image ``b``. (The official code of Wu et al.
            feeds the two one-way distances, in normalised coordinates, to the two directed
            edges of MMG: ``symmetric=False`` with the arguments in both orders.)
        normalized: measure in undistorted normalised image coordinates (``K^-1`` applied,
            i.e. units of focal length) with ``E``, instead of undistorted pixels with ``F``.
        pairwise: all pairs: ``[*, Na, 2] x [*, Nb, 2] -> [*, Na, Nb]`` (MMG's candidate
            pairs between two views); otherwise element-wise ``[*, N]``.
        iterations: undistortion steps (see ``undistort_points``).

    Returns:
        ``[*, N]`` or ``[*, Na, Nb]``: px, or normalised units when ``normalized``.
    """
    x_a, x_b = torch.as_tensor(x_a), torch.as_tensor(x_b)
    _check_points(x_a, "x_a", "epipolar_distance")
    _check_points(x_b, "x_b", "epipolar_distance")
    if not pairwise and x_a.shape[-2] != x_b.shape[-2]:
        raise ValueError(
            f"epipolar_distance: x_a has {x_a.shape[-2]} points and x_b {x_b.shape[-2]}; "
            "element-wise distances need the same number (or pass pairwise=True)"
        )
    ua = undistort_points(x_a, cam_a, iterations=iterations, return_pixels=not normalized)
    ub = undistort_points(x_b, cam_b, iterations=iterations, return_pixels=not normalized)
    dtype = torch.promote_types(ua.dtype, ub.dtype)
    cam_a, cam_b = cam_a.to(dtype), cam_b.to(dtype)
    M = essential_matrix(cam_a, cam_b) if normalized else fundamental_matrix(cam_a, cam_b)
    return _distance_from_matrix(
        ua.to(dtype), ub.to(dtype), M, symmetric=symmetric, pairwise=pairwise
    )
