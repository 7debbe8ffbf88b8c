"""The volumetric detector's voxel grid: its voxel counts (:func:`grid_bins`) and their memory
budget (:func:`check_grid_budget`), the voxel centres, training crops and fused input volume
of a frame (:class:`DetectorGrid`), and the person centres of an output volume
(:func:`volume_peaks`). The package docstring (:mod:`mvgnn.models.volumetric_detector`)
describes the grid, the crops and the sub-voxel refinement."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.heatmaps import CENTRE_CHANNEL, NUM_CHANNELS
from mvgnn.geometry import BudgetError, check_budget
from mvgnn.models.volumetric import fused_evidence
from mvgnn.nn.v2v import cube_grid

__all__ = [
    "GRID_BYTES_PER_VIEW",
    "GRID_BYTES_PER_VOXEL",
    "INPUT_CHANNELS",
    "Crop",
    "DetectorGrid",
    "check_grid_budget",
    "grid_bins",
    "volume_peaks",
]

#: The choices of ``input_channels``: the centre channel alone, or all 16 evidence channels.
INPUT_CHANNELS = ("centre", "all")

#: A crop of a voxel grid: its first voxel's indices and its voxel counts, ``[x, y, z]`` each.
Crop = tuple[Sequence[int], Sequence[int]]

#: Peak memory of :meth:`VolumetricPersonDetector.detect` per voxel: this much, plus
#: :data:`GRID_BYTES_PER_VIEW` per view (measured: ~1.1-1.2 KB a voxel with 5 views, the
#: grid's coordinates, the per-view reads, the fused volume and the V2V activations).
GRID_BYTES_PER_VOXEL = 200
GRID_BYTES_PER_VIEW = 200


def grid_bins(space_size: Sequence[float], voxel_mm: float, factor: int) -> list[int]:
    """Voxel centres per axis for a box of ``space_size [3]`` (mm) at a fixed ``voxel_mm``:
    ``ceil(size / voxel_mm)`` (at least 2), rounded up to a multiple of ``factor``."""
    ratios = [float(s) / voxel_mm for s in space_size]
    if not all(math.isfinite(r) for r in ratios):  # e.g. a denormal voxel_mm
        raise BudgetError(
            f"voxel_mm {voxel_mm:g} mm over space_size {list(space_size)} mm: more voxels than "
            "can be counted; raise voxel_mm"
        )
    counts = [max(2, math.ceil(r - 1e-9)) for r in ratios]
    return [factor * math.ceil(c / factor) for c in counts]


def check_grid_budget(bins: Sequence[int], views: int, what: str, fix: str) -> None:
    """Raise :class:`~mvgnn.geometry.sanity.BudgetError` when a grid of ``bins`` voxel
    centres per axis, read through ``views`` cameras, would need more than the memory budget
    (:data:`~mvgnn.geometry.sanity.MEMORY_BUDGET_BYTES`); ``what`` and ``fix`` go into the
    message with the voxel count."""
    voxels = math.prod(int(b) for b in bins)
    check_budget(
        voxels * (GRID_BYTES_PER_VOXEL + GRID_BYTES_PER_VIEW * max(1, int(views))),
        f"{what}: a volumetric grid of {' x '.join(str(int(b)) for b in bins)} = {voxels:.3g} "
        "voxels",
        fix,
    )


def _crop_slices(crop: Crop) -> tuple[slice, slice, slice]:
    start, size = crop
    return tuple(slice(int(a), int(a) + int(n)) for a, n in zip(start, size, strict=True))


def _voxel_coordinates(index: Tensor, bins: Tensor, centre: Tensor, size: Tensor) -> Tensor:
    """Voxel centres ``[..., 3]`` (mm) of (possibly fractional) indices ``[..., 3]``."""
    return centre - size / 2 + index * size / (bins - 1)


def _voxel_index(points: Tensor, bins: Tensor, centre: Tensor, size: Tensor) -> Tensor:
    """The fractional voxel indices ``[..., 3]`` of ``points [..., 3]`` (mm): the inverse of
    :func:`_voxel_coordinates`."""
    return (points - (centre - size / 2)) * (bins - 1) / size


def volume_peaks(
    volume: Tensor,
    space_center: Tensor,
    space_size: Tensor,
    *,
    max_people: int = 10,
    threshold: float = 0.3,
    nms_voxels: int = 1,
) -> tuple[Tensor, Tensor]:
    """The person centres of a root-likelihood volume over a capture box.

    Args:
        volume: ``[Bx, By, Bz]`` scores, indexed ``[x, y, z]`` over the voxel centres of
            :func:`~mvgnn.nn.v2v.cube_grid` ``(bins, space_size, space_center)``.
        space_center, space_size: the box ``[3]`` (mm).
        max_people: at most this many peaks (the highest).
        threshold: peaks scoring below this are dropped.
        nms_voxels: a peak is a voxel that is the maximum of the ``(2 nms_voxels + 1)^3``
            cube around it (0: every voxel).

    Returns:
        centres ``[P, 3]`` (mm, float64), refined to sub-voxel precision by the log-parabola
        fit of the package docstring, and their scores ``[P]`` (the output at the peak voxel,
        the volume's dtype), highest first.
    """
    if volume.dim() != 3:
        raise ValueError(
            f"volume_peaks: volume has shape {tuple(volume.shape)}, expected [Bx, By, Bz]"
        )
    scores = volume.detach()
    if nms_voxels > 0:
        k = 2 * nms_voxels + 1
        pooled = F.max_pool3d(scores[None, None], k, stride=1, padding=nms_voxels)[0, 0]
        scores = torch.where(scores == pooled, scores, torch.full_like(scores, -math.inf))
    flat = scores.flatten()
    top, order = flat.topk(min(int(max_people), flat.numel()))
    keep = (top >= threshold) & torch.isfinite(top)  # suppressed voxels are -inf
    top, order = top[keep], order[keep]
    shape = torch.tensor(volume.shape)
    index = torch.stack(torch.unravel_index(order.cpu(), tuple(volume.shape)), dim=-1)  # [P, 3]
    # Zero padding: a neighbour outside the grid reads 0, not positive, so that axis keeps
    # the voxel centre.
    padded = F.pad(volume.detach().cpu().double(), (1, 1, 1, 1, 1, 1))
    middle = padded[tuple((index + 1).unbind(-1))]
    offset = torch.zeros(index.shape, dtype=torch.float64)
    for axis in range(3):
        step = torch.zeros(3, dtype=torch.long)
        step[axis] = 1
        left = padded[tuple((index + 1 - step).unbind(-1))]
        right = padded[tuple((index + 1 + step).unbind(-1))]
        usable = (left > 0) & (middle > 0) & (right > 0)
        # log f of a Gaussian f is a parabola, whose vertex is the peak's exact position.
        log_l, log_m, log_r = (t.clamp(min=1e-300).log() for t in (left, middle, right))
        curvature = log_l - 2 * log_m + log_r
        usable = usable & (curvature < 0)
        vertex = 0.5 * (log_l - log_r) / torch.where(usable, curvature, -1.0)
        offset[:, axis] = torch.where(usable, vertex.clamp(-0.5, 0.5), 0.0)
    centre = torch.as_tensor(space_center, dtype=torch.float64).cpu()
    size = torch.as_tensor(space_size, dtype=torch.float64).cpu()
    centres = _voxel_coordinates(index.double() + offset, shape.double(), centre, size)
    return centres, top.to(volume.dtype)


class DetectorGrid:
    """A detector's voxel grid and its training crops: plain settings (picklable), what
    :class:`VolumetricPersonDetector` and its transform :class:`TrainingGrids` share. The
    arguments are the detector's (``pooling_factor``: its network's; ``name``: for errors)."""

    def __init__(self, *, bins: Sequence[int], voxel_mm: float | None, pooling_factor: int,
                 input_channels: str, train_crop: Sequence[int] | None, crop_near_root: float,
                 name: str = "VolumetricPersonDetector"):  # fmt: skip
        self.bins, self.voxel_mm = [int(b) for b in bins], voxel_mm
        self.pooling_factor, self.input_channels = int(pooling_factor), input_channels
        self.train_crop = None if train_crop is None else [int(c) for c in train_crop]
        self.crop_near_root, self.name = float(crop_near_root), name

    @property
    def num_input_channels(self) -> int:
        """``C``: 16 (``input_channels="all"``) or 1 (``"centre"``)."""
        return NUM_CHANNELS if self.input_channels == "all" else 1

    def bins_for(self, frame: Frame) -> list[int]:
        """The voxel centres per axis ``[Bx, By, Bz]`` of ``frame``'s capture box."""
        voxel = self.voxel_mm
        if voxel is None:
            return list(self.bins)
        sizes = torch.as_tensor(frame.space_size, dtype=torch.float64).reshape(3).tolist()
        return grid_bins(sizes, voxel, self.pooling_factor)

    def num_voxels(self, frame: Frame) -> int:
        """How many voxels the detector evaluates for ``frame`` (``Bx By Bz``)."""
        return math.prod(self.bins_for(frame))

    def voxel_centres(self, frame: Frame, crop: Crop | None = None) -> Tensor:
        """The voxel centres ``[Bx By Bz, 3]`` (mm, float64), x slowest, z fastest; with
        ``crop = (start, size)`` (voxel indices ``[3]``, voxel counts ``[3]``) those of the
        crop's ``[cx cy cz, 3]`` voxels, the very same points as the full grid's there.
        A grid whose detection would need more than the memory budget is refused
        (:func:`check_grid_budget`), naming ``voxel_mm`` and the voxel count."""
        bins = self.bins_for(frame)
        voxel = self.voxel_mm
        check_grid_budget(
            bins, frame.num_views, f"{self.name}: " + (
                f"voxel_mm {voxel:g} mm over space_size "
                f"{[round(float(v), 1) for v in frame.space_size]} mm" if voxel is not None
                else f"bins {list(bins)}"
            ),
            "raise voxel_mm or give a smaller capture space",
        )  # fmt: skip
        grid = cube_grid(bins, frame.space_size, frame.space_center, dtype=torch.float64)
        if crop is None:
            return grid
        return grid.view(*bins, 3)[_crop_slices(crop)].reshape(-1, 3)

    def sample_crop(
        self, frame: Frame, roots: Tensor, generator: torch.Generator | None = None
    ) -> Crop:
        """A training crop ``(start, size)`` of ``frame``'s grid (voxel indices and counts
        ``[x, y, z]``, plain ints) around one of the ground-truth ``roots [R, 3]`` (mm) with
        probability ``crop_near_root``, else anywhere (package docstring)."""
        if self.train_crop is None:
            raise ValueError(f"{self.name}: sample_crop needs train_crop set")
        bins = torch.tensor(self.bins_for(frame))
        size = torch.minimum(torch.tensor(self.train_crop), bins)
        draw = torch.rand(4, generator=generator, dtype=torch.float64)
        if roots.shape[0] > 0 and draw[0] < self.crop_near_root:
            pick = int(torch.randint(roots.shape[0], (1,), generator=generator))
            index = _voxel_index(
                roots[pick].double().cpu(), bins.double(), frame.space_center.double(),
                frame.space_size.double(),
            )  # fmt: skip
            # The root lands within the middle half of the crop, uniformly.
            offset = (draw[1:] - 0.5) * size / 2
            start = (index - (size - 1) / 2 - offset).round().long()
        else:
            start = (draw[1:] * (bins - size + 1)).floor().long()
        start = torch.minimum(start.clamp(min=0), bins - size)
        return start.tolist(), size.tolist()

    def volume(
        self, frame: Frame, crop: Crop | None = None, *, source: FeatureSource | None = None
    ) -> Tensor:
        """The fused input volume ``[C, Bx, By, Bz]`` (float32, indexed ``[x, y, z]``) of
        ``frame``: per voxel the mean over the views that see it of the joint channels 0..14
        then the centre channel (``"all"``), or of the centre channel alone (``"centre"``).
        With ``crop = (start, size)``: only the crop's voxels, ``[C, cx, cy, cz]``.
        ``source``: as in :func:`~mvgnn.models.volumetric.fused_evidence`."""
        points = self.voxel_centres(frame, crop)
        fused, _ = fused_evidence(frame, points, with_centre=True, source=source)  # [N, 16]
        if self.input_channels == "centre":
            fused = fused[:, CENTRE_CHANNEL : CENTRE_CHANNEL + 1]
        shape = self.bins_for(frame) if crop is None else list(crop[1])
        return fused.float().T.reshape(-1, *shape).contiguous()
