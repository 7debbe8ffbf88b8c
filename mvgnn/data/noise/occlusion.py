"""Which projected joints other people hide (:func:`occlusion_mask`), and the image and
projection helpers the synthesis and the detection statistics share (see
:mod:`mvgnn.data.noise`).
"""

from __future__ import annotations

import numpy as np
from torch import Tensor

from mvgnn.data.noise.model import (
    _MIN_DEPTH_MM,
    _SKELETON,
    DetectionNoiseModel,
)
from mvgnn.geometry import Camera, project

__all__ = ["occlusion_mask"]

# Occlusion capsules: the canonical15 limbs plus the two flanks of the torso (shoulder to
# hip), so that the torso is covered by the spine capsule and its sides.
_SEGMENTS = (*_SKELETON.limbs, (3, 6), (9, 12))
_SEGMENT_KIND = tuple(
    "torso" if s == (0, 2) else "head" if s == (0, 1) else "limb" for s in _SEGMENTS
)


def _segment_radii(model: DetectionNoiseModel) -> np.ndarray:
    radius = {
        "torso": model.occlusion_torso_radius_mm,
        "head": model.occlusion_head_radius_mm,
        "limb": model.occlusion_limb_radius_mm,
    }
    return np.array([radius[k] for k in _SEGMENT_KIND])


def occlusion_mask(
    pixels: np.ndarray,
    depth: np.ndarray,
    focal_px: np.ndarray,
    model: DetectionNoiseModel | None = None,
) -> np.ndarray:
    """Which joints lie inside the projected body of another person nearer the camera.

    Args:
        pixels: ``[V, P, 15, 2]`` projected canonical15 joints (px).
        depth: ``[V, P, 15]`` their depths in each camera (mm).
        focal_px: ``[V]`` focal length of each view (px).
        model: supplies the capsule radii and the depth margin (generic defaults if None).

    Returns:
        ``[V, P, 15]`` bool: joint ``j`` of person ``p`` is within ``radius * focal / depth``
        px of a limb/torso/head segment of a person ``q != p`` whose segment (mean of its
        ends' depths) is nearer than the joint's depth minus the margin.
    """
    model = DetectionNoiseModel() if model is None else model
    V, P, J = depth.shape
    if P < 2:
        return np.zeros((V, P, J), dtype=bool)
    a_idx, b_idx = (np.array(i) for i in zip(*_SEGMENTS, strict=True))
    a, b = pixels[:, :, a_idx], pixels[:, :, b_idx]  # [V, P, S, 2]
    seg_depth = (depth[:, :, a_idx] + depth[:, :, b_idx]) / 2  # [V, P, S]
    seg_valid = (depth[:, :, a_idx] > _MIN_DEPTH_MM) & (depth[:, :, b_idx] > _MIN_DEPTH_MM)
    radius = _segment_radii(model) * focal_px[:, None, None] / np.maximum(seg_depth, 1.0)
    # Point-to-segment distances, x and y apart (fewer temporaries than [..., 2] arrays):
    # axes [V, P (joint owner), J, Q (occluder), S].
    ax, ay = a[..., 0][:, None, None], a[..., 1][:, None, None]
    abx, aby = (b[..., 0] - a[..., 0])[:, None, None], (b[..., 1] - a[..., 1])[:, None, None]
    length2 = np.maximum(abx * abx + aby * aby, 1e-9)
    qx = pixels[..., 0][:, :, :, None, None]
    qy = pixels[..., 1][:, :, :, None, None]
    dx, dy = qx - ax, qy - ay
    t = np.clip((dx * abx + dy * aby) / length2, 0.0, 1.0)
    dx -= t * abx
    dy -= t * aby
    inside = dx * dx + dy * dy < (radius * radius)[:, None, None]
    nearer = seg_depth[:, None, None] < depth[:, :, :, None, None] - model.occlusion_depth_margin_mm
    other = ~np.eye(P, dtype=bool)[None, :, None, :, None]
    occluded = inside & nearer & seg_valid[:, None, None] & other
    return occluded.any(axis=(-1, -2))


def _image_mask(pixels: np.ndarray, sizes: np.ndarray, margin: float) -> np.ndarray:
    """``pixels [V, ..., 2]`` inside the images ``sizes [V, 2]`` (pixel centres 0..W-1)."""
    shape = (sizes.shape[0],) + (1,) * (pixels.ndim - 2)
    w = sizes[:, 0].reshape(shape) - 1.0
    h = sizes[:, 1].reshape(shape) - 1.0
    x, y = pixels[..., 0], pixels[..., 1]
    return (x >= margin) & (x <= w - margin) & (y >= margin) & (y <= h - margin)


def _project_np(points: Tensor, cameras: Camera) -> tuple[np.ndarray, np.ndarray]:
    pixels, depth = project(points, cameras, return_depth=True)
    return pixels.detach().cpu().double().numpy(), depth.detach().cpu().double().numpy()
