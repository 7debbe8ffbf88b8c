"""The capture space a config does not give: :func:`capture_space_from_cameras`, the box over
the floor region that enough cameras see (see :mod:`mvgnn.data.synthetic`).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from mvgnn.data.synthetic.visibility import _Visibility
from mvgnn.geometry import Camera, check_budget

__all__ = ["capture_space_from_cameras"]

#: Floor points whose visibility is computed at once, times the views (bounds the memory of
#: the capture-space search whatever the rig: ~150 bytes per point and view).
_FLOOR_CHUNK = 2**20
#: Bytes per floor point held by the capture-space search (lattice indices, the points).
_FLOOR_POINT_BYTES = 64


def _covered_floor(
    cameras: Camera,
    centres: np.ndarray,
    min_views: int,
    floor_z: float,
    grid_step: float,
    max_distance: float,
    margin_px: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The floor points ``[N, 3]`` of the lattice of :func:`capture_space_from_cameras` seen
    by at least ``min_views`` cameras within ``max_distance`` of each, and ``seen [V, N]``.

    The lattice is ``np.arange(low, high + grid_step, grid_step)`` on x and y over the camera
    centres' box widened by ``max_distance``; only its points within ``max_distance`` (per
    axis) of some camera are visited, since a point farther from every camera counts for
    none. So the cost grows with the number of cameras, not with the distance between them
    (a camera 1000 km off costs what a near one costs), and a grid that would still need more
    than :data:`~mvgnn.geometry.sanity.MEMORY_BUDGET_BYTES` is refused with its size.
    """
    num_views = centres.shape[0]
    low = centres[:, :2].min(0) - max_distance
    high = centres[:, :2].max(0) + max_distance
    # np.arange's points exactly: its length, and start + i * ((start + step) - start).
    count = np.ceil((high + grid_step - low) / grid_step)
    delta = (low + grid_step) - low
    first = np.clip(np.floor((centres[:, :2] - max_distance - low) / delta) - 1, 0, count - 1)
    last = np.clip(np.ceil((centres[:, :2] + max_distance - low) / delta) + 1, 0, count - 1)
    per_camera = np.prod(last - first + 1, axis=1)  # [V] lattice points near each camera
    total = float(per_camera.sum())
    check_budget(
        total * _FLOOR_POINT_BYTES,
        f"capture_space_from_cameras: the floor lattice at grid_step {grid_step:g} mm within "
        f"max_distance {max_distance:g} mm of {num_views} cameras ({total:.3g} points)",
        "raise grid_step or lower max_distance, or give the capture space (space_center, "
        "space_size)",
    )
    first, last = first.astype(np.int64), last.astype(np.int64)
    rows, cols = (int(c) for c in count)
    if rows * cols <= total:  # the cameras' squares overlap: the whole lattice is smaller
        lattice = np.stack(np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij"),
                           axis=-1).reshape(-1, 2)  # fmt: skip
    else:  # [N, 2] (i, j), in the order of the whole lattice's points
        squares = [
            np.stack(np.meshgrid(np.arange(first[v, 0], last[v, 0] + 1),
                                 np.arange(first[v, 1], last[v, 1] + 1), indexing="ij"),
                     axis=-1).reshape(-1, 2)
            for v in range(num_views)
        ]  # fmt: skip
        lattice = np.concatenate(squares)
        if rows * cols < 2**62:  # unique by the flat index: 10x faster than by rows
            flat = np.unique(lattice[:, 0] * cols + lattice[:, 1])
            lattice = np.stack([flat // cols, flat % cols], axis=-1)
        else:
            lattice = np.unique(lattice, axis=0)
    visibility = _Visibility(cameras, margin_px)
    chunk = max(1, _FLOOR_CHUNK // num_views)
    floors, seens = [], []
    for start in range(0, lattice.shape[0], chunk):
        index = lattice[start : start + chunk]
        floor = np.stack([low[0] + index[:, 0] * delta[0], low[1] + index[:, 1] * delta[1],
                          np.full(index.shape[0], floor_z, dtype=np.float64)], axis=-1)  # fmt: skip
        seen = visibility(floor)  # [V, n]
        seen &= np.linalg.norm(floor[None, :, :2] - centres[:, None, :2], axis=-1) <= max_distance
        keep = np.flatnonzero(seen.sum(0) >= min_views)
        floors.append(floor[keep])
        seens.append(seen[:, keep])
    return np.concatenate(floors), np.concatenate(seens, axis=1)


def capture_space_from_cameras(
    cameras: Camera,
    *,
    min_views: int = 2,
    floor_z: float = 0.0,
    height: float = 2000.0,
    grid_step: float = 200.0,
    min_angle_deg: float = 30.0,
    max_distance: float = 20000.0,
    margin_px: float = 0.0,
) -> tuple[Tensor, Tensor]:
    """The capture space a rig covers: the box over the floor region its cameras cover.

    A floor point (``z = floor_z``) is covered when at least ``min_views`` cameras see it
    (see :func:`visible_in_views`; ``margin_px`` from the border, at most ``max_distance``
    mm away horizontally) and two of them see it from directions at least
    ``min_angle_deg`` apart. Without the angle, pairs of cameras that look the same way
    "cover" long thin strips out to the horizon where nothing can be triangulated; 30 deg
    gives boxes close to the hand-set spaces of VoxelPose (Shelf 8 x 8 m, Campus 12 x 12 m,
    Panoptic 8 x 8 m). The floor is sampled on a grid of step ``grid_step`` mm over the
    camera centres' box widened by ``max_distance``.

    Args:
        cameras: the rig camera ``[V]``.

    Returns:
        ``(center [3], size [3])`` in mm (float32): the bounding box of the covered floor
        points (widened by half a grid step), with z spanning ``[floor_z, floor_z + height]``.

    Raises:
        ValueError: when no floor point is covered (or a setting is out of range).
    """
    if cameras.K.dim() != 3:
        raise ValueError("capture_space_from_cameras: cameras must be a rig camera [V]")
    num_views = int(cameras.K.shape[0])
    if not 2 <= min_views <= num_views:
        raise ValueError(
            f"capture_space_from_cameras: min_views = {min_views}, expected 2..{num_views} "
            f"(the rig has {num_views} cameras)"
        )
    if grid_step <= 0 or height <= 0 or max_distance <= 0 or not 0 <= min_angle_deg < 180:
        raise ValueError(
            "capture_space_from_cameras: expected grid_step, height, max_distance > 0 and "
            f"0 <= min_angle_deg < 180, got {grid_step}, {height}, {max_distance}, "
            f"{min_angle_deg}"
        )
    centres = cameras.center.detach().cpu().double().numpy()  # [V, 3]
    floor, seen = _covered_floor(cameras, centres, min_views, floor_z, grid_step, max_distance,
                                 margin_px)  # fmt: skip
    rays = floor[None] - centres[:, None]
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)  # [V, N, 3]
    cos_max = math.cos(math.radians(min_angle_deg))
    wide_pair = np.zeros(len(floor), dtype=bool)
    for a in range(num_views):
        for b in range(a + 1, num_views):
            wide = np.einsum("nc,nc->n", rays[a], rays[b]) <= cos_max
            wide_pair |= seen[a] & seen[b] & wide
    kept = floor[wide_pair]
    if kept.shape[0] == 0:
        raise ValueError(
            f"capture_space_from_cameras: no floor point (z = {floor_z} mm) within "
            f"{max_distance} mm of the cameras is seen by {min_views} of the {num_views} "
            f"cameras from directions {min_angle_deg} deg apart; check the rig's world frame "
            "(z up, floor at z = floor_z) or give the capture space explicitly"
        )
    lo = kept[:, :2].min(0) - grid_step / 2
    hi = kept[:, :2].max(0) + grid_step / 2
    center = [*((lo + hi) / 2), floor_z + height / 2]
    size = [*(hi - lo), height]
    return torch.tensor(center, dtype=torch.float32), torch.tensor(size, dtype=torch.float32)
