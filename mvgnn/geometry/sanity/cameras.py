"""The checks of the cameras themselves: copies and far-off cameras
(:func:`camera_warnings`), absurd distortion (:func:`distortion_problems`) and cameras that see
none of the capture box (:func:`unseen_space_warnings`); see :mod:`mvgnn.geometry.sanity`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from mvgnn.geometry.camera import Camera
from mvgnn.geometry.sanity.limits import (
    BOX_SAMPLES,
    FAR_CAMERA_MM,
    FAR_FACTOR,
    FOV_SLACK,
    MAX_CORNER_FACTOR,
    MAX_K1,
    MAX_TANGENTIAL,
    _centres,
    _distances,
    _numbers,
)

__all__ = [
    "camera_warnings",
    "distortion_problems",
    "unseen_space_warnings",
]


def _corner_radius(camera: Camera) -> float | None:
    """The distorted normalised radius of the image corner farthest from the principal point
    (``None`` without an image size)."""
    width, height = (float(v) for v in camera.image_size.tolist())
    if width <= 0 or height <= 0:
        return None
    K = camera.K.detach().cpu().double()
    fx, skew, cx, fy, cy = K[0, 0], K[0, 1], K[0, 2], K[1, 1], K[1, 2]
    right, bottom = width - 1, height - 1
    corners = torch.tensor(
        [[0.0, 0.0], [right, 0.0], [0.0, bottom], [right, bottom]], dtype=torch.float64
    )
    y = (corners[:, 1] - cy) / fy
    x = (corners[:, 0] - cx - skew * y) / fx
    return float(torch.sqrt(x * x + y * y).max())


def _radial(dist: np.ndarray, corner: float) -> tuple[float, float | None]:
    """``(r_u, r_fold)``: the undistorted radius whose distorted radius reaches ``corner`` on
    the monotone part of OpenCV's radial model ``r (1 + k1 r^2 + k2 r^4 + k3 r^6)`` (``inf``
    where it never does: it folds, or grows too slowly within 4x the corner radius), and the
    radius where the model stops increasing, if it does before reaching the corner."""
    k1, k2, k3 = dist[0], dist[1], dist[4]
    r = np.linspace(0.0, max(4.0 * corner, 1.0), 8001)
    r2 = r * r
    radial = r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3)))
    slope = 1 + r2 * (3 * k1 + r2 * (5 * k2 + r2 * 7 * k3))
    falling = np.flatnonzero(slope <= 0)
    stop = falling[0] if falling.size else r.size
    reached = np.flatnonzero(radial[:stop] >= corner)
    if reached.size:
        return float(r[reached[0]]), None
    return math.inf, (float(r[stop - 1]) if falling.size else None)


def distortion_problems(camera: Camera) -> list[str]:
    """What is absurd about one camera's distortion (an empty list when nothing): ``|k1| >
    1``; ``|p1|`` or ``|p2| > 0.1``; a radial model that stops increasing inside the image
    (points past that radius map back inward: the model folds); one that moves the image
    corner by more than 3x (in or out)."""
    dist = camera.dist.detach().cpu().double().numpy().reshape(5)
    problems = []
    if abs(dist[0]) > MAX_K1:
        problems.append(f"|k1| = {abs(dist[0]):.3g} > {MAX_K1:g}")
    for name, value in (("p1", dist[2]), ("p2", dist[3])):
        if abs(value) > MAX_TANGENTIAL:
            problems.append(f"|{name}| = {abs(value):.3g} > {MAX_TANGENTIAL:g}")
    corner = _corner_radius(camera)
    if corner is None or corner == 0 or not dist[[0, 1, 4]].any():
        return problems
    undistorted, fold = _radial(dist, corner)
    fx = float(camera.K[0, 0])
    if fold is not None:
        folded = fold * (1 + fold**2 * (dist[0] + fold**2 * (dist[1] + fold**2 * dist[4])))
        problems.append(
            f"the radial model folds back {folded * fx:.0f} px from the principal point, inside "
            f"the image (its corner is {corner * fx:.0f} px away): farther points map back inward"
        )
    elif undistorted == math.inf or not (
        1 / MAX_CORNER_FACTOR <= corner / undistorted <= MAX_CORNER_FACTOR
    ):
        factor = corner / undistorted if undistorted > 0 else math.inf
        problems.append(f"it moves the image corner by a factor of {factor:.3g}")
    return problems


def _fov_radius2(camera: Camera) -> float:
    """The squared undistorted normalised radius a seen point may have (``inf``: no limit)."""
    corner = _corner_radius(camera)
    if corner is None:
        return math.inf
    dist = camera.dist.detach().cpu().double().numpy().reshape(5)
    undistorted = corner if not dist[[0, 1, 4]].any() else _radial(dist, corner)[0]
    if undistorted == math.inf:  # it folds: the radius where it stops increasing
        undistorted = _radial(dist, corner)[1] or corner
    return (undistorted * FOV_SLACK) ** 2


def camera_warnings(cameras: Camera, names: Sequence[str], *, source: str = "rig") -> list[str]:
    """Warnings naming the cameras of ``cameras [V]`` (mm) that are identical to another, far
    from the others, or absurdly distorted (module docstring)."""
    names = [str(n) for n in names]
    out = []
    count = len(names)
    centres = _centres(cameras)
    K = cameras.K.detach().cpu().double().numpy()
    R = cameras.R.detach().cpu().double().numpy()
    distances = _distances(centres)
    for a in range(count):
        for b in range(a + 1, count):
            scale = max(abs(K[a, 0, 0]), 1.0)
            if (
                distances[a, b] < 1.0
                and np.abs(R[a] - R[b]).max() < 1e-4
                and np.abs(K[a] - K[b]).max() < 1e-6 * scale
            ):
                out.append(
                    f"{source}: cameras {names[a]!r} and {names[b]!r} are identical (same K, R "
                    "and t): a copied calibration? the second adds nothing to triangulate from"
                )
    if count >= 2:
        nearest = np.where(np.eye(count, dtype=bool), np.inf, distances)
        gap, other = nearest.min(1), nearest.argmin(1)
        typical = float(np.median(gap))
        if count == 2 and gap[0] > FAR_CAMERA_MM:
            out.append(
                f"{source}: cameras {names[0]!r} and {names[1]!r} are {gap[0] / 1000:.4g} m "
                "apart, more than a rig for people spans (2-50 m): a wrong t (units, sign or "
                "a typo)?"
            )
        for v in range(count if count > 2 else 0):
            if gap[v] > FAR_CAMERA_MM and gap[v] > FAR_FACTOR * typical:
                out.append(
                    f"{source}: camera {names[v]!r} is {gap[v] / 1000:.4g} m from the nearest "
                    f"other camera ({names[int(other[v])]!r}; the rig's cameras are "
                    f"{typical / 1000:.3g} m from their nearest, median): a wrong t (units, sign "
                    "or a typo)?"
                )
    for v in range(count):
        problems = distortion_problems(cameras[v])
        if problems:
            values = _numbers(cameras.dist[v].tolist(), 3)
            out.append(
                f"{source}: camera {names[v]!r} has absurd distortion: {'; '.join(problems)} "
                f"(dist = (k1, k2, p1, p2, k3) = {values}); check its calibration"
            )
    return out


def _box_points(center: np.ndarray, size: np.ndarray) -> np.ndarray:
    axes = [
        np.linspace(c - s / 2, c + s / 2, n)
        for c, s, n in zip(center, size, BOX_SAMPLES, strict=True)
    ]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _sees(camera: Camera, points: np.ndarray) -> bool:
    """Whether one camera sees any of ``points [N, 3]`` (mm): in front, within its field of
    view, inside its image (an image size of 0: anywhere in front)."""
    R = camera.R.detach().cpu().double().numpy()
    t = camera.t.detach().cpu().double().numpy()
    x_cam = points @ R.T + t
    depth = x_cam[:, 2]
    front = depth > 0
    if not front.any():
        return False
    x, y = x_cam[front, 0] / depth[front], x_cam[front, 1] / depth[front]
    width, height = (float(v) for v in camera.image_size.tolist())
    if width <= 0 or height <= 0:
        return True
    r2 = x * x + y * y
    k1, k2, p1, p2, k3 = camera.dist.detach().cpu().double().numpy().reshape(5)
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    K = camera.K.detach().cpu().double().numpy()
    u = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
    v = K[1, 1] * yd + K[1, 2]
    inside = (u >= -0.5) & (v >= -0.5) & (u <= width - 0.5) & (v <= height - 0.5)
    return bool((inside & (r2 <= _fov_radius2(camera))).any())


def unseen_space_warnings(
    cameras: Camera,
    names: Sequence[str],
    center,
    size,
    *,
    source: str = "rig",
    keys: tuple[str, str] = ("space_center", "space_size"),
    derived: bool = False,
) -> list[str]:
    """Warnings for the cameras of ``cameras [V]`` that see no part of the capture box
    ``center, size [3]`` (mm; a grid of :data:`BOX_SAMPLES` points through it), or one
    warning when none does, with the distance from the box to the nearest camera."""
    center = np.asarray(torch.as_tensor(center, dtype=torch.float64).reshape(3))
    size = np.asarray(torch.as_tensor(size, dtype=torch.float64).reshape(3))
    points = _box_points(center, size)
    blind = [v for v in range(len(names)) if not _sees(cameras[v], points)]
    box = (
        f"the capture space derived from the cameras (centre {_numbers(center)}, size "
        f"{_numbers(size)} mm)"
        if derived
        else f"the capture space ({keys[0]} = {_numbers(center)}, {keys[1]} = {_numbers(size)} mm)"
    )
    if blind and len(blind) == len(names):
        centres = _centres(cameras)
        gap = np.linalg.norm(np.maximum(np.abs(centres - center) - size / 2, 0.0), axis=-1)
        v = int(gap.argmin())
        return [
            f"{source}: no camera sees {box}; the nearest camera ({names[v]!r}) is "
            f"{gap[v] / 1000:.4g} m from it: the box is elsewhere, or the cameras' R or t are "
            "wrong"
        ]
    return [
        f"{source}: camera {names[v]!r} sees none of {box}: a wrong R or t, or it looks "
        "elsewhere (it adds nothing there)"
        for v in blind
    ]
