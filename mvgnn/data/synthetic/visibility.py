"""Which views see which points: :func:`visible_in_views` and the numpy :class:`_Visibility`
the sampler and the capture-space search call (see :mod:`mvgnn.data.synthetic`).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from mvgnn.geometry import Camera, undistort_points

__all__ = ["FOV_SLACK", "MIN_DEPTH_MM", "visible_in_views"]

# Points closer to a camera than this are "behind" it for visibility (mm).
MIN_DEPTH_MM = 100.0
# A point counts as inside an image only if its undistorted radius is at most this much
# beyond the radius of the image corners: far outside the field of view, OpenCV's
# polynomial distortion folds points back into the image, which would fake visibility.
FOV_SLACK = 1.05


class _Visibility:
    """Which views see which points, in numpy float64 (the sampler's inner loop: torch's
    per-call overhead dominates on batches of a few hundred points).

    The model is OpenCV's (:func:`mvgnn.geometry.project`): ``x_cam = R X + t``, 5-term
    distortion of the normalised coordinates, then ``K``.
    """

    def __init__(self, cameras: Camera, margin_px: float = 0.0):
        self.R = cameras.R.detach().cpu().double().numpy()  # [V, 3, 3]
        self.t = cameras.t.detach().cpu().double().numpy()  # [V, 3]
        self.K = cameras.K.detach().cpu().double().numpy()
        self.dist = cameras.dist.detach().cpu().double().numpy()  # [V, 5]
        self.size = cameras.image_size.detach().cpu().double().numpy()  # [V, 2]
        self.margin_px = float(margin_px)
        self.corner_radius2 = _corner_radius2(cameras.to(torch.float64)).numpy()

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """``[V, N]`` bool for world points ``[N, 3]`` (mm)."""
        x_cam = np.einsum("vij,nj->vni", self.R, points) + self.t[:, None, :]  # [V, N, 3]
        depth = x_cam[..., 2]
        x = x_cam[..., 0] / np.maximum(depth, 1e-6)
        y = x_cam[..., 1] / np.maximum(depth, 1e-6)
        r2 = x * x + y * y
        k1, k2, p1, p2, k3 = (self.dist[:, i, None] for i in range(5))
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        K = self.K
        u = K[:, 0, 0, None] * xd + K[:, 0, 1, None] * yd + K[:, 0, 2, None]
        v = K[:, 1, 1, None] * yd + K[:, 1, 2, None]
        m = self.margin_px
        inside = (u >= m) & (v >= m)
        inside &= (u <= self.size[:, 0, None] - 1 - m) & (v <= self.size[:, 1, None] - 1 - m)
        return (depth > MIN_DEPTH_MM) & (r2 <= self.corner_radius2[:, None]) & inside


def _corner_radius2(cameras: Camera) -> Tensor:
    """``[V]``: the squared undistorted normalised radius of each image's farthest corner,
    widened by :data:`FOV_SLACK`."""
    size = cameras.image_size.to(cameras.dtype)  # [V, 2]
    w, h = size[:, 0] - 1, size[:, 1] - 1
    zero = torch.zeros_like(w)
    corners = torch.stack(
        [torch.stack(c, dim=-1) for c in ((zero, zero), (w, zero), (zero, h), (w, h))], dim=1
    )  # [V, 4, 2]
    normalized = undistort_points(corners, cameras)
    return (normalized**2).sum(-1).amax(-1) * FOV_SLACK**2


def visible_in_views(points, cameras: Camera, *, margin_px: float = 0.0) -> Tensor:
    """Which views see each point: ``[V, N]`` bool for world points ``[N, 3]`` (mm).

    A view sees a point when the point is in front of the camera (depth > 100 mm), inside
    the field of view (its undistorted radius at most 5% beyond the image corners': far
    outside it, OpenCV's polynomial distortion folds points back into the image) and its
    distorted projection lies inside the image, at least ``margin_px`` from the border.
    """
    points = np.asarray(torch.as_tensor(points, dtype=torch.float64).cpu())
    if points.ndim != 2 or points.shape[-1] != 3:
        raise ValueError(f"visible_in_views: points has shape {points.shape}, expected [N, 3]")
    if cameras.K.dim() != 3:
        raise ValueError("visible_in_views: cameras must be a rig camera [V]")
    return torch.from_numpy(_Visibility(cameras, margin_px)(points))
