"""Projection through a :class:`~mvgnn.geometry.camera.Camera`, its inverse, and pixel rays.

OpenCV's model: ``x_cam = R X + t``; normalised coordinates ``(x, y) = x_cam[:2] / x_cam[2]``;
5-coefficient distortion ``(k1, k2, p1, p2, k3)`` applied to them; pixels ``K [x_d, y_d, 1]``.

Broadcasting rule (every function here): a camera with batch shape ``B`` (``[]`` for one
camera, ``[V]`` for a rig) and points ``[*P, N, D]`` give ``[*broadcast(B, P), N, ...]``: the
camera's batch dimensions line up with the points' dimensions *before* the point axis ``N``,
right-aligned as in numpy. So

* ``project(points [N, 3], rig.cameras [V])`` -> ``[V, N, 2]`` (every point in every view);
* ``project(points [V, N, 3], rig.cameras [V])`` -> ``[V, N, 2]`` (view ``v``'s own points);
* ``project(points [T, 1, N, 3], rig.cameras [V])`` -> ``[T, V, N, 2]``.

Everything is plain torch (float32 or float64, any device) and differentiable with respect
to the points and the camera fields. Inputs are promoted to a common floating dtype.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from mvgnn.geometry.camera import Camera

__all__ = [
    "Rays",
    "distort_normalized",
    "in_image",
    "pixel_rays",
    "project",
    "undistort_points",
    "world_to_camera",
]

# OpenCV's cv2.undistortPoints stops after 5 fixed-point steps; more steps converge further
# (each step shrinks the error by roughly the distortion's slope, |k1| r^2 for radial terms).
DEFAULT_UNDISTORT_ITERATIONS = 20


class Rays(NamedTuple):
    """Rays through pixels: ``origin`` (camera centre, mm) and unit ``direction``, both
    ``[*, N, 3]`` in world coordinates."""

    origin: Tensor
    direction: Tensor


def _check_last_dim(tensor: Tensor, size: int, name: str, func: str) -> None:
    if tensor.dim() < 2 or tensor.shape[-1] != size:
        raise ValueError(
            f"{func}: {name} has shape {tuple(tensor.shape)}, expected [..., N, {size}]"
        )


def _common(tensor, camera: Camera, name: str, func: str) -> tuple[Tensor, Camera]:
    """``tensor`` and ``camera`` in one floating dtype, on the camera's device."""
    tensor = torch.as_tensor(tensor, device=camera.device)
    dtype = torch.promote_types(tensor.dtype, camera.dtype)
    if not dtype.is_floating_point:
        dtype = torch.get_default_dtype()
    try:
        torch.broadcast_shapes(camera.batch_shape, tensor.shape[:-2])
    except RuntimeError:
        raise ValueError(
            f"{func}: camera batch shape {tuple(camera.batch_shape)} does not broadcast with "
            f"the batch shape {tuple(tensor.shape[:-2])} of {name} {tuple(tensor.shape)} "
            "(the camera's dimensions line up with those before the point axis N)"
        ) from None
    return tensor.to(dtype), camera.to(dtype)


def world_to_camera(points: Tensor, camera: Camera) -> Tensor:
    """World points ``[*P, N, 3]`` (mm) -> camera coordinates ``[*broadcast(B, P), N, 3]`` (mm).

    ``x_cam = R X + t``; ``x_cam[..., 2]`` is the depth along the optical axis.
    """
    _check_last_dim(torch.as_tensor(points), 3, "points", "world_to_camera")
    points, camera = _common(points, camera, "points", "world_to_camera")
    if points.dim() == 2 and camera.R.dim() == 3:
        # Every point in every view: one [N, 3] x [3, 3 V] product rather than the batched
        # [V, N, 3] x [V, 3, 3] one, which has no fast path in float64.
        views = camera.R.shape[0]
        x_cam = torch.addmm(camera.t.reshape(3 * views), points, camera.R.reshape(3 * views, 3).T)
        return x_cam.view(-1, views, 3).transpose(0, 1)  # [V, N, 3], a view
    # [*P, N, 3] @ [*B, 3, 3] broadcasts the batch dims exactly as the module rule says.
    return points @ camera.R.transpose(-1, -2) + camera.t.unsqueeze(-2)


def distort_normalized(normalized: Tensor, dist: Tensor) -> Tensor:
    """OpenCV's distortion on normalised coordinates.

    Args:
        normalized: undistorted normalised image coordinates ``[*P, N, 2]`` (``x_cam / z``).
        dist: ``[*B, 5]`` = (k1, k2, p1, p2, k3), ``B`` broadcastable with ``P``.

    Returns:
        distorted normalised coordinates ``[*broadcast(B, P), N, 2]``:
        ``x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)`` and
        ``y_d = y (...) + p1 (r^2 + 2 y^2) + 2 p2 x y``.
    """
    _check_last_dim(normalized, 2, "normalized", "distort_normalized")
    if dist.shape[-1:] != (5,):
        raise ValueError(
            f"distort_normalized: dist has shape {tuple(dist.shape)}, expected [..., 5]"
        )
    k1, k2, p1, p2, k3 = (dist[..., i, None] for i in range(5))  # each [*B, 1]
    x, y = normalized[..., 0], normalized[..., 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy2 = 2 * x * y
    x_d = x * radial + p1 * xy2 + p2 * (r2 + 2 * x * x)
    y_d = y * radial + p1 * (r2 + 2 * y * y) + p2 * xy2
    return torch.stack([x_d, y_d], dim=-1)


def _to_pixels(normalized: Tensor, K: Tensor) -> Tensor:
    """Normalised (distorted) coordinates ``[*, N, 2]`` -> pixels with ``K [*B, 3, 3]``."""
    # Element-wise (u = fx x + skew y + cx, v = fy y + cy) rather than a batched product
    # with an inner dimension of 2, which takes no fast path.
    fx, skew, cx = K[..., 0, 0, None], K[..., 0, 1, None], K[..., 0, 2, None]
    fy, cy = K[..., 1, 1, None], K[..., 1, 2, None]
    x, y = normalized[..., 0], normalized[..., 1]
    return torch.stack([fx * x + skew * y + cx, fy * y + cy], dim=-1)


def _from_pixels(pixels: Tensor, K: Tensor) -> Tensor:
    """Pixels ``[*, N, 2]`` -> normalised coordinates (``K^-1``, skew included)."""
    fx, skew, cx = K[..., 0, 0, None], K[..., 0, 1, None], K[..., 0, 2, None]
    fy, cy = K[..., 1, 1, None], K[..., 1, 2, None]
    y = (pixels[..., 1] - cy) / fy
    x = (pixels[..., 0] - cx - skew * y) / fx
    return torch.stack([x, y], dim=-1)


def project(
    points: Tensor, camera: Camera, *, distort: bool = True, return_depth: bool = False
) -> Tensor | tuple[Tensor, Tensor]:
    """World points ``[*P, N, 3]`` (mm) -> pixels ``[*broadcast(B, P), N, 2]``.

    Args:
        points: world coordinates in mm.
        camera: batch shape ``B`` (see the module's broadcasting rule).
        distort: apply the camera's distortion (OpenCV's model, as ``cv2.projectPoints``);
            ``False`` gives the ideal pinhole projection ``K [R | t] X``.
        return_depth: also return the depth ``z`` of each point in the camera, ``[..., N]``
            (mm); points with ``z <= 0`` lie behind the camera and their pixels mean nothing.

    Returns:
        pixels ``[..., N, 2]``, or ``(pixels, depth)``.
    """
    x_cam = world_to_camera(points, camera)
    camera = camera.to(x_cam.dtype)
    depth = x_cam[..., 2]
    normalized = x_cam[..., :2] / depth.unsqueeze(-1)
    # Zero coefficients distort nothing: skipping them gives the same finite pixels and
    # saves a dozen passes over the points (a third of CRG's projection time on Shelf).
    if distort and camera.has_distortion:
        normalized = distort_normalized(normalized, camera.dist)
    pixels = _to_pixels(normalized, camera.K)
    return (pixels, depth) if return_depth else pixels


def in_image(pixels: Tensor, depth: Tensor, image_size: Tensor) -> Tensor:
    """``[V, N]`` bool: in front of camera ``v`` (``depth [V, N] > 0``, mm) and inside its
    image (``pixels [V, N, 2]`` within the outer edges of the border pixels of
    ``image_size [V, 2]``, (width, height) px): where camera ``v`` sees the point."""
    size = image_size.to(pixels.dtype)[:, None, :]
    return (depth > 0) & (pixels >= -0.5).all(-1) & (pixels <= size - 0.5).all(-1)


def undistort_points(
    pixels: Tensor,
    camera: Camera,
    *,
    iterations: int = DEFAULT_UNDISTORT_ITERATIONS,
    return_pixels: bool = False,
) -> Tensor:
    """Remove the distortion from pixels, like ``cv2.undistortPoints``.

    The same fixed-point scheme as OpenCV: start from ``K^-1 u`` and repeat
    ``x <- (x_d - tangential(x)) / radial(x)``. OpenCV does 5 steps by default
    (``iterations=5`` reproduces ``cv2.undistortPoints`` to ~1e-13 px); the default here does
    more, which inverts :func:`distort_normalized` to ~1e-12 px on moderate distortion
    (k1 ~ -0.3 at 1000 x 800 px, fx ~ 1000 px), where 5 steps leave ~1e-5 px. Like OpenCV's,
    the scheme converges slowly, or not at all, for strong distortion far from the centre.
    The steps stop early once one moved no point by more than 4 ulps (the fixed point).

    Args:
        pixels: observed (distorted) pixels ``[*P, N, 2]``.
        camera: batch shape ``B`` (see the module's broadcasting rule).
        iterations: fixed-point steps; 0 only applies ``K^-1``.
        return_pixels: return undistorted pixels (``K`` applied again, i.e.
            ``cv2.undistortPoints(..., P=K)``) instead of normalised coordinates.

    Returns:
        ``[*broadcast(B, P), N, 2]``: undistorted normalised coordinates, or pixels.
    """
    _check_last_dim(torch.as_tensor(pixels), 2, "pixels", "undistort_points")
    pixels, camera = _common(pixels, camera, "pixels", "undistort_points")
    distorted = _from_pixels(pixels, camera.K)
    if not camera.has_distortion:  # every step would return K^-1 u exactly
        iterations = 0
    k1, k2, p1, p2, k3 = (camera.dist[..., i, None] for i in range(5))
    x0, y0 = distorted[..., 0], distorted[..., 1]
    x, y = x0, y0
    # The steps stop early once a step moves no point by more than a few ulps: the fixed
    # point is reached (each step costs a dozen small tensor ops, most of a frame's matching
    # time on mild distortion, where it converges in a handful of steps).
    tolerance = 4 * torch.finfo(x0.dtype).eps if x0.is_floating_point() else 0.0
    for step in range(iterations):
        r2 = x * x + y * y
        inv_radial = 1 / (1 + r2 * (k1 + r2 * (k2 + r2 * k3)))
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        previous = x, y
        x, y = (x0 - dx) * inv_radial, (y0 - dy) * inv_radial
        if step % 4 == 3 and x.numel():
            moved = torch.maximum((x - previous[0]).abs().max(), (y - previous[1]).abs().max())
            if moved <= tolerance:
                break
    normalized = torch.stack([x, y], dim=-1)
    return _to_pixels(normalized, camera.K) if return_pixels else normalized


def pixel_rays(
    pixels: Tensor, camera: Camera, *, iterations: int = DEFAULT_UNDISTORT_ITERATIONS
) -> Rays:
    """Back-project pixels ``[*P, N, 2]`` into world rays (undistorting first).

    Returns:
        :class:`Rays` with ``origin`` = the camera centre ``C = -R^T t`` (mm), expanded to
        ``[*broadcast(B, P), N, 3]``, and the unit ``direction`` ``R^T [x, y, 1] / |.|`` of
        the same shape, pointing out of the camera (towards positive depth).
    """
    normalized = undistort_points(pixels, camera, iterations=iterations)
    camera = camera.to(normalized.dtype)
    ray_cam = torch.cat([normalized, torch.ones_like(normalized[..., :1])], dim=-1)
    # Row vectors times R is R^T applied to each ray: camera -> world rotation.
    direction = ray_cam @ camera.R
    direction = direction / direction.norm(dim=-1, keepdim=True)
    origin = camera.center.unsqueeze(-2).expand(direction.shape)
    return Rays(origin, direction)
