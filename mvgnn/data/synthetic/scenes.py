"""One scene's people: :class:`Scene` and :class:`SceneSampler`, bounded rejection sampling of
poses from the pose bank on the capture space's floor (see :mod:`mvgnn.data.synthetic`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from mvgnn.data.synthetic.visibility import _Visibility
from mvgnn.geometry import Camera

__all__ = ["CANONICAL_JOINTS", "ROOT", "Scene", "SceneSampler", "SceneSamplingError"]

CANONICAL_JOINTS = 15
ROOT = 2  # hip_centre in canonical15


class SceneSamplingError(RuntimeError):
    """The sampler's settings make placing the people impossible (or too unlikely)."""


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
