"""Synthetic multi-person scenes in a real rig's space: the image-free training data.

The recipe of VoxelPose / Faster VoxelPose / PlaneSweepPose: take real 3D poses from a pose
bank, turn each about the vertical axis through its root, place the people on the floor of
the rig's capture space (apart from each other, each seen by at least two cameras, and now
and then close to someone else), project them through the real cameras and turn the
projections into noisy 2D evidence (:func:`mvgnn.data.noise.synthesize_evidence`).

* :func:`capture_space_from_cameras`: where a config gives no capture space, the box over
  the floor region that enough cameras see.
* :class:`SceneSampler`: one scene's poses ``[P, 15, 3]`` (canonical15, mm, world, z up)
  from a :class:`numpy.random.Generator`, by bounded rejection sampling.
* :class:`SyntheticFrames`: a streaming, seeded ``IterableDataset`` of :class:`Frame` s.

World convention: z up, the floor at ``z = floor_z`` (0 by default), lengths in mm.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import IterableDataset, get_worker_info

from mvgnn.data.frame import Evidence2D, Frame
from mvgnn.geometry import Camera, check_budget, undistort_points

__all__ = [
    "Scene",
    "SceneSampler",
    "SceneSamplingError",
    "SyntheticFrames",
    "capture_space_from_cameras",
    "validation_scenes",
    "visible_in_views",
]

CANONICAL_JOINTS = 15
ROOT = 2  # hip_centre in canonical15
# Points closer to a camera than this are "behind" it for visibility (mm).
MIN_DEPTH_MM = 100.0
# A point counts as inside an image only if its undistorted radius is at most this much
# beyond the radius of the image corners: far outside the field of view, OpenCV's
# polynomial distortion folds points back into the image, which would fake visibility.
FOV_SLACK = 1.05


class SceneSamplingError(RuntimeError):
    """The sampler's settings make placing the people impossible (or too unlikely)."""


# --- visibility ---------------------------------------------------------------------------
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


# --- capture space ------------------------------------------------------------------------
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


# --- scenes -------------------------------------------------------------------------------
@dataclass
class Scene:
    """One sampled scene.

    Attributes:
        poses: ``[P, 15, 3]`` float32, canonical15, mm, world (z up).
        yaw_deg: ``[P]`` the turn of each bank pose about the vertical through its root.
        placed_near: ``[P]`` bool, whether the person was placed close to an earlier one.
        views_seeing: ``[P]`` how many views see the person (root and enough joints).
    """

    poses: Tensor
    yaw_deg: np.ndarray
    placed_near: np.ndarray
    views_seeing: np.ndarray

    @property
    def num_people(self) -> int:
        return int(self.poses.shape[0])


def _pair(value, name: str) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"SceneSampler: {name} = {value!r}, expected [low, high]") from None
    if not low <= high:
        raise ValueError(f"SceneSampler: {name} = [{low}, {high}], expected low <= high")
    return low, high


class SceneSampler:
    """Draws scenes of real poses placed in a rig's capture space (rejection sampling).

    For each scene: a number of people uniform in ``[min_people, max_people]``; for each
    person a bank pose (``pose_bank.sample``), turned about the vertical through its root
    by a yaw uniform in ``rotation_range_deg``, its root put on the floor (``z`` of the
    bank's floor = ``floor_z``) at an ``(x, y)`` uniform in the capture box, or, with
    probability ``near_probability`` (for every person after the first), at a distance
    uniform in ``[min_distance, near_distance]`` from an earlier person (the VoxelPose
    recipe, so that close and occluding pairs are common). A candidate is accepted when its
    root lies in the capture box, it keeps ``min_distance`` from everyone placed (between
    roots, or with ``separation="footprint"`` between footprint discs: each the disc about
    the root holding all of its joints' ground positions, at least ``min_distance`` apart),
    and at least ``min_views`` views see its root and at least ``min_visible_fraction`` of
    its joints (:func:`visible_in_views`, ``margin_px`` from the border).

    Every person gets ``tries_per_person`` candidates (drawn in batches of
    ``batch_size``); a person that finds no place restarts the scene, up to ``scene_tries``
    times, and then :class:`SceneSamplingError` says which test rejected the candidates.
    Settings that cannot work (``max_people`` discs of ``min_distance`` that do not fit in
    the box) fail at construction.

    Args:
        cameras: the rig camera ``[V]``.
        space_center, space_size: the capture box ``[3]`` (mm); only its x-y extent bounds
            the roots (see :func:`capture_space_from_cameras`).
        pose_bank: a :class:`~mvgnn.data.pose_bank.PoseBank` (anything with
            ``sample(generator, n) -> [n, 15, 3]``); the shipped one if None.
        Every other argument is a plain value (a config key of the same name).
    """

    def __init__(
        self,
        cameras: Camera,
        *,
        space_center: Sequence[float],
        space_size: Sequence[float],
        pose_bank=None,
        min_people: int = 1,
        max_people: int = 5,
        rotation_range_deg: Sequence[float] = (-180.0, 180.0),
        floor_z: float = 0.0,
        min_distance: float = 500.0,
        separation: str = "root",
        near_probability: float = 0.3,
        near_distance: float = 1000.0,
        min_views: int = 2,
        min_visible_fraction: float = 0.75,
        margin_px: float = 0.0,
        tries_per_person: int = 64,
        batch_size: int = 16,
        scene_tries: int = 20,
    ):
        if cameras.K.dim() != 3:
            raise ValueError("SceneSampler: cameras must be a rig camera [V]")
        num_views = int(cameras.K.shape[0])
        self.cameras = cameras
        self.space_center = torch.as_tensor(space_center, dtype=torch.float32).reshape(3)
        self.space_size = torch.as_tensor(space_size, dtype=torch.float32).reshape(3)
        if (self.space_size[:2] <= 0).any():
            raise ValueError(f"SceneSampler: space_size = {space_size}, expected x, y > 0 (mm)")
        if not 0 <= int(min_people) <= int(max_people):
            raise ValueError(
                f"SceneSampler: people range [{min_people}, {max_people}], expected "
                "0 <= min_people <= max_people"
            )
        if not 1 <= int(min_views) <= num_views:
            raise ValueError(
                f"SceneSampler: min_views = {min_views}, expected 1..{num_views} (the rig has "
                f"{num_views} cameras)"
            )
        if separation not in ("root", "footprint"):
            raise ValueError(
                f"SceneSampler: separation = {separation!r}, expected 'root' or 'footprint'"
            )
        checks = (
            ("near_probability", near_probability, 0.0 <= near_probability <= 1.0, "in [0, 1]"),
            ("min_visible_fraction", min_visible_fraction, 0 <= min_visible_fraction <= 1,
             "in [0, 1]"),
            ("min_distance", min_distance, min_distance >= 0, ">= 0 mm"),
            ("near_distance", near_distance, near_distance >= min_distance, ">= min_distance"),
            ("tries_per_person", tries_per_person, tries_per_person >= 1, ">= 1"),
            ("batch_size", batch_size, batch_size >= 1, ">= 1"),
            ("scene_tries", scene_tries, scene_tries >= 1, ">= 1"),
        )  # fmt: skip
        for name, value, ok, expected in checks:
            if not ok:
                raise ValueError(f"SceneSampler: {name} = {value}, expected {expected}")
        self.min_people, self.max_people = int(min_people), int(max_people)
        self.rotation_range_deg = _pair(rotation_range_deg, "rotation_range_deg")
        self.floor_z = float(floor_z)
        self.min_distance = float(min_distance)
        self.separation = separation
        self.near_probability = float(near_probability)
        self.near_distance = float(near_distance)
        self.min_views = int(min_views)
        self.min_visible_joints = math.ceil(float(min_visible_fraction) * CANONICAL_JOINTS)
        self.margin_px = float(margin_px)
        self.tries_per_person = int(tries_per_person)
        self.batch_size = int(batch_size)
        self.scene_tries = int(scene_tries)
        self._low = (self.space_center[:2] - self.space_size[:2] / 2).double().numpy()
        self._high = (self.space_center[:2] + self.space_size[:2] / 2).double().numpy()
        self._check_room()
        if pose_bank is None:
            from mvgnn.data.pose_bank import load_pose_bank

            pose_bank = load_pose_bank()
        self.pose_bank = pose_bank
        self._visibility = _Visibility(cameras, self.margin_px)

    def _check_room(self) -> None:
        """Refuse a box too small for ``max_people`` discs ``min_distance`` apart."""
        if self.max_people < 2 or self.min_distance == 0:
            return
        radius = self.min_distance / 2
        width, depth = (self._high - self._low) + 2 * radius
        # The densest packing of equal discs in the plane covers pi / (2 sqrt 3) of it.
        needed = self.max_people * math.pi * radius**2 / (math.pi / (2 * math.sqrt(3)))
        if needed > width * depth:
            raise SceneSamplingError(
                f"SceneSampler: {self.max_people} people {self.min_distance} mm apart do not fit "
                f"in a capture box of {self._high[0] - self._low[0]:.0f} x "
                f"{self._high[1] - self._low[1]:.0f} mm; lower max_people or min_distance, or "
                "enlarge space_size"
            )

    @property
    def num_views(self) -> int:
        return int(self.cameras.K.shape[0])

    def sample(self, generator: np.random.Generator) -> Scene:
        """One scene, all randomness from ``generator`` (same state, same scene)."""
        count = int(generator.integers(self.min_people, self.max_people + 1))
        reasons = {"outside the box": 0, "too close": 0, "not seen": 0}
        for _ in range(self.scene_tries):
            scene = self._try_scene(generator, count, reasons)
            if scene is not None:
                return scene
        raise SceneSamplingError(
            f"SceneSampler: could not place {count} people in {self.scene_tries} tries "
            f"({self.tries_per_person} candidates per person); candidates rejected as "
            f"{', '.join(f'{k}: {v}' for k, v in reasons.items())}. Check the capture space "
            f"(centre {self.space_center.tolist()}, size {self.space_size.tolist()} mm) against "
            f"the cameras, min_views = {self.min_views}, min_distance = {self.min_distance} mm"
        )

    def _try_scene(self, rng: np.random.Generator, count: int, reasons: dict) -> Scene | None:
        roots, radii, poses, yaws, near_flags, seeing = [], [], [], [], [], []
        for k in range(count):
            near = k > 0 and rng.random() < self.near_probability
            placed = self._place_person(rng, np.array(roots).reshape(-1, 2), np.array(radii),
                                        near, reasons)  # fmt: skip
            if placed is None:
                return None
            pose, root, radius, yaw, views = placed
            roots.append(root)
            radii.append(radius)
            poses.append(pose)
            yaws.append(yaw)
            near_flags.append(near)
            seeing.append(views)
        stacked = np.stack(poses) if poses else np.zeros((0, CANONICAL_JOINTS, 3))
        return Scene(
            poses=torch.from_numpy(stacked.astype(np.float32)),
            yaw_deg=np.asarray(yaws, dtype=np.float64),
            placed_near=np.asarray(near_flags, dtype=bool),
            views_seeing=np.asarray(seeing, dtype=np.int64),
        )

    def _place_person(self, rng, roots: np.ndarray, radii: np.ndarray, near: bool, reasons):
        """``(pose [15, 3], root xy [2], footprint radius, yaw deg, views)`` or None."""
        left = self.tries_per_person
        while left > 0:
            n = min(self.batch_size, left)
            left -= n
            bank = np.asarray(self.pose_bank.sample(rng, n), dtype=np.float64)  # [n, 15, 3]
            yaw = rng.uniform(*self.rotation_range_deg, size=n)
            if near:
                anchor = roots[rng.integers(len(roots), size=n)]
                angle = rng.uniform(-math.pi, math.pi, size=n)
                dist = rng.uniform(self.min_distance, self.near_distance, size=n)
                xy = anchor + dist[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1)
            else:
                xy = rng.uniform(self._low, self._high, size=(n, 2))
            # Turn about the vertical through the root, then set the root on (x, y).
            local = bank - np.concatenate(
                [bank[:, ROOT : ROOT + 1, :2], np.zeros((n, 1, 1))], axis=-1
            )
            c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
            rot = np.zeros((n, 3, 3))
            rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = c, -s, s, c
            rot[:, 2, 2] = 1.0
            world = local @ rot.transpose(0, 2, 1)
            world[..., :2] += xy[:, None, :]
            world[..., 2] += self.floor_z
            radius = np.linalg.norm(local[..., :2], axis=-1).max(-1)  # [n]

            inside = ((xy >= self._low) & (xy <= self._high)).all(-1)
            separated = np.ones(n, dtype=bool)
            if len(roots):
                gap = np.linalg.norm(xy[:, None, :] - roots[None], axis=-1)  # [n, placed]
                need = np.full_like(gap, self.min_distance)
                if self.separation == "footprint":
                    need = np.maximum(need, radius[:, None] + radii[None])
                separated = (gap >= need).all(-1)
            views = self._views_seeing(world)
            seen = views >= self.min_views
            reasons["outside the box"] += int((~inside).sum())
            reasons["too close"] += int((inside & ~separated).sum())
            reasons["not seen"] += int((inside & separated & ~seen).sum())
            ok = np.flatnonzero(inside & separated & seen)
            if ok.size:
                i = int(ok[0])
                return world[i], xy[i], float(radius[i]), float(yaw[i]), int(views[i])
        return None

    def _views_seeing(self, world: np.ndarray) -> np.ndarray:
        """``[n]``: for candidates ``[n, 15, 3]``, the views that see the root and enough joints."""
        n = world.shape[0]
        seen = self._visibility(world.reshape(-1, 3)).reshape(-1, n, CANONICAL_JOINTS)
        good = seen[..., ROOT] & (seen.sum(-1) >= self.min_visible_joints)  # [V, n]
        return good.sum(0)


# --- the streaming dataset ----------------------------------------------------------------
EvidenceFn = Callable[[Tensor, Camera, object, np.random.Generator], Evidence2D]


def _rank() -> tuple[int, int]:
    """``(rank, world size)`` under torch.distributed, ``(0, 1)`` otherwise."""
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        return torch.distributed.get_rank(), torch.distributed.get_world_size()
    return 0, 1


class SyntheticFrames(IterableDataset):
    """An epoch of ``num_scenes`` synthetic :class:`~mvgnn.data.frame.Frame` s, made on the fly.

    Scene ``i`` of epoch ``e`` is drawn from ``numpy.random.default_rng([seed, e, i])``
    (the sampler first, then the evidence), so it does not depend on how many DataLoader
    workers or DDP ranks share the work, the same seed gives the same scenes, and another
    epoch gives others. Nothing is cached: memory stays flat however long the epoch.

    Sharing: the scene indices are cut into blocks of ``block_size`` (set it to the
    DataLoader's batch size); DDP ranks take every ``world``-th block (the last
    ``num_blocks % world`` blocks are dropped so that every rank steps equally often) and
    DataLoader workers every ``workers``-th block of their rank. Each worker thus yields
    whole batches, so ``len(DataLoader)`` is exact with any number of workers, and the
    DataLoader's round robin over the workers returns the blocks in order.

    The epoch is :attr:`epoch`; ``set_epoch`` sets it. With ``advance_epochs`` (training),
    each pass over the dataset moves its own copy on by one, so that consecutive epochs
    differ even where nobody calls ``set_epoch`` (e.g. persistent DataLoader workers);
    without it (validation), every pass yields the same scenes.

    With a :attr:`transform` (a module's graph transform, :mod:`mvgnn.data.transforms`) the
    dataset yields ``transform(frame, sample_generator(seed, e, i))`` instead of the frame:
    scene, evidence and graph noise are all a function of ``(seed, e, i)``.

    Args:
        sampler: the :class:`SceneSampler` (its cameras are the frames' cameras).
        noise_model: a :class:`~mvgnn.data.noise.DetectionNoiseModel`; the shipped default
            (fitted to real Shelf detections) if None.
        num_scenes: scenes per epoch.
        seed: the run's seed.
        view_names: one label per view, carried by each frame.
        evidence_fn: ``(poses [P, 15, 3], cameras [V], noise_model, generator) ->
            Evidence2D``; :func:`mvgnn.data.noise.synthesize_evidence` if None (given
            false-person poses from the pose bank).
        false_person_pool: how many bank poses to offer the default evidence function for
            its false persons, per scene.
        block_size: scenes per block (see above).
        source: the frames' ``source`` label.
        transform: ``(frame, generator) -> sample``, applied to each frame (None: frames).
    """

    def __init__(
        self,
        sampler: SceneSampler,
        noise_model=None,
        *,
        num_scenes: int,
        seed: int = 0,
        epoch: int = 0,
        advance_epochs: bool = True,
        view_names: Sequence[str] | None = None,
        evidence_fn: EvidenceFn | None = None,
        false_person_pool: int = 4,
        block_size: int = 1,
        source: str = "synthetic",
        transform: Callable | None = None,
    ):
        super().__init__()
        if num_scenes < 0 or seed < 0 or epoch < 0 or block_size < 1:
            raise ValueError(
                f"SyntheticFrames: num_scenes = {num_scenes}, seed = {seed}, epoch = {epoch}, "
                f"block_size = {block_size}; expected each >= 0 and block_size >= 1"
            )
        if view_names is not None and len(view_names) != sampler.num_views:
            raise ValueError(
                f"SyntheticFrames: {len(view_names)} view names for {sampler.num_views} views"
            )
        if noise_model is None:
            from mvgnn.data.noise import DetectionNoiseModel

            noise_model = DetectionNoiseModel.default()
        self.sampler = sampler
        self.noise_model = noise_model
        self.num_scenes = int(num_scenes)
        self.seed = int(seed)
        self.epoch = int(epoch)
        self.advance_epochs = bool(advance_epochs)
        self.view_names = None if view_names is None else [str(v) for v in view_names]
        self.evidence_fn = evidence_fn
        self.false_person_pool = int(false_person_pool)
        self.block_size = int(block_size)
        self.source = source
        self.transform = transform

    def _rank_blocks(self) -> range:
        """The blocks of this DDP rank."""
        num_blocks = -(-self.num_scenes // self.block_size)
        rank, world = _rank()
        return range(rank, num_blocks - num_blocks % world if world > 1 else num_blocks, world)

    def _block(self, block: int) -> range:
        return range(block * self.block_size, min(self.num_scenes, (block + 1) * self.block_size))

    def __len__(self) -> int:
        """Scenes per epoch on this rank (all of them without DDP)."""
        return sum(len(self._block(b)) for b in self._rank_blocks())

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def generator(self, index: int, epoch: int | None = None) -> np.random.Generator:
        """The generator of scene ``index`` of ``epoch`` (default: the current one)."""
        epoch = self.epoch if epoch is None else int(epoch)
        return np.random.default_rng([self.seed, epoch, int(index)])

    def frame(self, index: int, epoch: int | None = None) -> Frame:
        """Scene ``index`` of ``epoch`` (default: the current one) as a frame."""
        rng = self.generator(index, epoch)
        scene = self.sampler.sample(rng)
        cameras = self.sampler.cameras
        if self.evidence_fn is None:
            from mvgnn.data.noise import synthesize_evidence

            pool = None
            if self.false_person_pool > 0:
                pool = torch.from_numpy(
                    np.asarray(self.sampler.pose_bank.sample(rng, self.false_person_pool))
                )
            evidence = synthesize_evidence(
                scene.poses, cameras, self.noise_model, rng, false_person_poses=pool
            )
        else:
            evidence = self.evidence_fn(scene.poses, cameras, self.noise_model, rng)
        return Frame(
            cameras=cameras,
            evidence=evidence,
            poses=scene.poses,
            person_ids=torch.arange(scene.num_people),
            pose_joints="canonical15",
            space_center=self.sampler.space_center.clone(),
            space_size=self.sampler.space_size.clone(),
            view_names=self.view_names,
            index=int(index),
            source=self.source,
        )

    def sample(self, index: int, epoch: int | None = None):
        """What the dataset yields for scene ``index`` of ``epoch``: the frame, or its
        :attr:`transform` drawn from ``sample_generator(seed, epoch, index)``."""
        epoch = self.epoch if epoch is None else int(epoch)
        frame = self.frame(index, epoch)
        if self.transform is None:
            return frame
        from mvgnn.data.transforms import sample_generator

        return self.transform(frame, sample_generator(self.seed, epoch, index))

    def __iter__(self):
        epoch = self.epoch
        if self.advance_epochs:
            self.epoch += 1
        info = get_worker_info()
        worker, workers = (0, 1) if info is None else (info.id, info.num_workers)
        for block in self._rank_blocks()[worker::workers]:
            for index in self._block(block):
                yield self.sample(index, epoch)


def validation_scenes(
    cameras: Camera,
    space_center: Sequence[float],
    space_size: Sequence[float],
    *,
    num_scenes: int = 100,
    seed: int = 1,
    view_names: Sequence[str] | None = None,
    sampler: SceneSampler | None = None,
    noise_model=None,
) -> list[Frame]:
    """``num_scenes`` synthetic frames through a rig and its capture space, for choosing a
    setting (e.g. a clustering threshold) on scenes of the rig the test frames come from,
    never on the test frames themselves. The sampler's defaults and the validation seed
    (1) of the data configs: through the Shelf rig these are the first scenes of
    ``data=synthetic_shelf``'s validation set."""
    if sampler is None:
        sampler = SceneSampler(cameras, space_center=space_center, space_size=space_size)
    frames = SyntheticFrames(
        sampler, noise_model, num_scenes=num_scenes, seed=seed, advance_epochs=False,
        view_names=None if view_names is None else list(view_names),
        source="synthetic:validation",
    )  # fmt: skip
    return list(frames)
