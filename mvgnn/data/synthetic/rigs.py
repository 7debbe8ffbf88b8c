"""Random calibrated rigs: :class:`RigSampler` draws a rig of 3-8 pinhole cameras around a
capture space, in the layouts real multi-view setups use, so that modules can be trained
across rigs instead of on one (see :mod:`mvgnn.data.synthetic`).

World convention as the rest of the package: z up, the floor at ``z = 0``, millimetres; the
cameras are OpenCV pinholes (world -> camera ``x = R X + t``) without distortion.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from mvgnn.geometry import Camera, Rig, look_at_rotation

__all__ = ["RIG_LAYOUTS", "RigSampler"]

#: The layouts :class:`RigSampler` draws from: ``ring``, cameras spread all around the space;
#: ``arc``, on one side of it (a stage, a wall of cameras); ``corner``, in the corners of a
#: room and along its walls; ``mixed``, a ring whose cameras' distance and height vary widely.
RIG_LAYOUTS = ("ring", "arc", "corner", "mixed")

#: Image sizes of real capture cameras (w, h) px: HD broadcast, 720p, industrial 1.3 MP,
#: VGA, the Campus sequence's PAL quarter frame.
REAL_IMAGE_SIZES = ((1920, 1080), (1280, 720), (1280, 1024), (1032, 776), (640, 480), (360, 288))


def _pair(value, name: str, low: float = 0.0) -> tuple[float, float]:
    a, b = (float(v) for v in value)
    if not low <= a <= b or not math.isfinite(b):
        raise ValueError(
            f"RigSampler: {name} = {list(value)}, expected [low, high], {low} <= low <= high"
        )
    return a, b


@dataclass(frozen=True)
class RigSampler:
    """Draws random rigs: :meth:`sample` (a :class:`numpy.random.Generator` -> a
    :class:`~mvgnn.geometry.Rig`).

    Each rig: a layout from ``layouts``; a number of cameras uniform in ``num_cameras``; each
    camera at a horizontal distance uniform in ``distance_mm`` from the space centre and a
    height uniform in ``height_mm``, looking at a point above the centre (``target_height_mm``,
    plus a horizontal offset of up to ``target_jitter_mm``) with the world up; an image size
    from ``image_sizes`` (one for the whole rig, as real rigs use one camera model) and a
    horizontal field of view uniform in ``fov_deg``, the principal point within
    ``principal_jitter`` of the image centre (a share of the image size), no distortion.

    The capture space is not drawn: :func:`~mvgnn.data.synthetic.capture_space_from_cameras`
    derives it from the frusta, as for any rig.

    Args:
        num_cameras: ``[low, high]`` cameras per rig.
        layouts: the layouts drawn from (:data:`RIG_LAYOUTS`), uniformly.
        distance_mm, height_mm, target_height_mm: ``[low, high]`` each (mm).
        target_jitter_mm: the largest horizontal offset of a camera's aim (mm).
        fov_deg: ``[low, high]`` horizontal field of view (degrees).
        image_sizes: the ``(w, h)`` px drawn from (default: :data:`REAL_IMAGE_SIZES`).
        principal_jitter: the largest offset of the principal point (share of w and h).
        arc_deg: ``[low, high]`` the angle an ``arc`` layout spans (degrees).
    """

    num_cameras: Sequence[int] = (3, 8)
    layouts: Sequence[str] = RIG_LAYOUTS
    distance_mm: Sequence[float] = (3000.0, 6000.0)
    height_mm: Sequence[float] = (1000.0, 3500.0)
    target_height_mm: Sequence[float] = (800.0, 1200.0)
    target_jitter_mm: float = 500.0
    fov_deg: Sequence[float] = (50.0, 90.0)
    image_sizes: Sequence[Sequence[int]] = field(default=REAL_IMAGE_SIZES)
    principal_jitter: float = 0.02
    arc_deg: Sequence[float] = (90.0, 180.0)

    def __post_init__(self) -> None:
        low, high = (int(v) for v in self.num_cameras)
        if not 2 <= low <= high:
            raise ValueError(
                f"RigSampler: num_cameras = {list(self.num_cameras)}, expected [low, high] "
                "with 2 <= low <= high"
            )
        unknown = sorted(set(self.layouts) - set(RIG_LAYOUTS))
        if unknown or not self.layouts:
            raise ValueError(
                f"RigSampler: layouts {list(self.layouts)}, expected some of {list(RIG_LAYOUTS)}"
            )
        for name in ("distance_mm", "height_mm", "target_height_mm"):
            _pair(getattr(self, name), name)
        fov = _pair(self.fov_deg, "fov_deg", low=1.0)
        if fov[1] >= 170.0:
            raise ValueError(f"RigSampler: fov_deg = {list(self.fov_deg)}, expected below 170")
        _pair(self.arc_deg, "arc_deg")
        sizes = [tuple(int(v) for v in s) for s in self.image_sizes]
        if not sizes or any(len(s) != 2 or min(s) < 16 for s in sizes):
            raise ValueError(
                f"RigSampler: image_sizes {self.image_sizes}, expected (w, h) pairs of >= 16 px"
            )
        if self.target_jitter_mm < 0 or not 0 <= self.principal_jitter < 0.5:
            raise ValueError(
                "RigSampler: expected target_jitter_mm >= 0 and principal_jitter in [0, 0.5), "
                f"got {self.target_jitter_mm}, {self.principal_jitter}"
            )

    def sample(self, rng: np.random.Generator, *, dtype: torch.dtype = torch.float32) -> Rig:
        """A random rig (cameras named ``cam0`` ...) around the world origin."""
        layout = str(self.layouts[int(rng.integers(len(self.layouts)))])
        low, high = (int(v) for v in self.num_cameras)
        count = int(rng.integers(low, high + 1))
        azimuth, corner = self._azimuths(layout, count, rng)
        if layout == "mixed":
            distance = rng.uniform(self.distance_mm[0] * 0.7, self.distance_mm[1] * 1.3, count)
        else:
            distance = rng.uniform(*self.distance_mm, size=count)
        # A room's corners lie farther from its centre than the middles of its walls.
        distance = np.where(corner, distance * math.sqrt(2.0), distance)
        height = rng.uniform(*self.height_mm, size=count)
        width, height_px = (
            int(v) for v in self.image_sizes[int(rng.integers(len(self.image_sizes)))]
        )
        focal = 0.5 * width / math.tan(0.5 * math.radians(rng.uniform(*self.fov_deg)))
        centres = np.stack([distance * np.cos(azimuth), distance * np.sin(azimuth), height], -1)
        aim = rng.uniform(-1.0, 1.0, size=(count, 2)) * self.target_jitter_mm
        targets = np.concatenate([aim, rng.uniform(*self.target_height_mm, size=(count, 1))], -1)
        principal = 1.0 + rng.uniform(-1.0, 1.0, size=(count, 2)) * 2 * self.principal_jitter
        cameras = []
        for v in range(count):
            centre = torch.tensor(centres[v], dtype=torch.float64)
            rotation = look_at_rotation(centre, torch.tensor(targets[v], dtype=torch.float64))
            cx, cy = 0.5 * (width - 1) * principal[v, 0], 0.5 * (height_px - 1) * principal[v, 1]
            K = [[focal, 0.0, cx], [0.0, focal, cy], [0.0, 0.0, 1.0]]
            cameras.append(
                Camera.create(K, rotation, -(rotation @ centre), None, (width, height_px),
                              name=f"cam{v}", dtype=dtype, source="RigSampler")
            )  # fmt: skip
        return Rig(cameras)

    def sample_with_space(
        self,
        rng: np.random.Generator,
        *,
        tries: int = 20,
        dtype: torch.dtype = torch.float32,
        **space,
    ) -> tuple[Rig, torch.Tensor, torch.Tensor]:
        """A random rig and its capture space ``(centre [3], size [3])`` (mm, from
        :func:`~mvgnn.data.synthetic.capture_space_from_cameras` with the ``space`` keyword
        arguments; its ``max_distance`` defaults to the farthest camera distance, so that the
        space is the floor among the cameras, not the far field two of them happen to see);
        a rig whose cameras cover no floor together is drawn again, up to ``tries`` times."""
        from mvgnn.data.synthetic.space import capture_space_from_cameras

        space.setdefault("max_distance", float(self.distance_mm[1]))

        for _ in range(max(int(tries), 1)):
            rig = self.sample(rng, dtype=dtype)
            try:
                centre, size = capture_space_from_cameras(rig.cameras, **space)
            except ValueError:
                continue
            return rig, centre, size
        raise ValueError(
            f"RigSampler: no rig of {tries} drawn covered any floor with two cameras; widen "
            "fov_deg or bring distance_mm in"
        )

    def _azimuths(self, layout: str, count: int, rng: np.random.Generator):
        """The cameras' directions from the space centre (radians) and whether each stands
        in a corner of a room (``[count]`` bool), for ``layout``."""
        start = rng.uniform(0.0, 2 * np.pi)
        spread = rng.normal(0.0, 0.15, size=count)  # real rigs are not regular polygons
        corner = np.zeros(count, dtype=bool)
        if layout in ("ring", "mixed"):
            return start + 2 * np.pi * np.arange(count) / count + spread, corner
        if layout == "arc":
            span = math.radians(rng.uniform(*self.arc_deg))
            return start + span * np.linspace(0.0, 1.0, count) + 0.3 * spread, corner
        # corner: the four corners of a room first, then the middles of its walls, then again.
        slot = np.arange(count) % 8
        corner = slot < 4
        azimuth = np.where(corner, np.pi / 4 + np.pi / 2 * slot, np.pi / 2 * (slot - 4))
        return start + azimuth + 0.3 * spread, corner
