"""The volumetric person detector: VoxelPose's cuboid proposal network (CPN), image-free.

The baseline CRG is compared with (issue 8). The frame's whole capture box
(``frame.space_center`` / ``frame.space_size``, mm) is cut into ``bins = [Bx, By, Bz]`` voxel
centres (VoxelPose: 80 x 80 x 20), laid out as :func:`~mvgnn.nn.v2v.cube_grid` does: per
axis from ``centre - size / 2`` to ``centre + size / 2`` inclusive, ``size / (bins - 1)``
apart. With ``voxel_mm`` set the voxel size is fixed instead and the grid grows with the
space: ``bins = ceil(space_size / voxel_mm)`` per axis, rounded up to the network's pooling
factor (the spacing is then ``size / (bins - 1)``, within a few percent of ``voxel_mm``).

Each voxel centre is projected into every view and the evidence heatmaps
(:func:`~mvgnn.models.descriptors.frame_features`) are read there; the input volume is, per
voxel and channel, the mean over the views that *see* the voxel (in front of the camera,
inside the image), exactly :func:`mvgnn.models.volumetric.fused_evidence` (a voxel no view
sees reads 0). ``input_channels="all"`` gives the 15 joint channels and the person-centre
channel (16); ``"centre"`` the centre channel alone. VoxelPose fuses its 15 joint heatmaps.
A :class:`~mvgnn.nn.v2v.V2VNet` maps the volume to one root-likelihood volume.

Training (image-free, synthetic frames): the target of a voxel is ``exp(-d^2 / (2
sigma_mm^2))`` with ``d`` its distance to the nearest ground-truth root (``mid_hip``;
:func:`~mvgnn.models.crg.centre_target`, 0 everywhere in a frame without people), the loss the
mean squared error of the raw (sigmoid-free) output, as VoxelPose's L2 on the root heatmap.

Training crops (``train_crop``): the network is fully convolutional, so a training step need
not see the whole grid. With ``train_crop = [cx, cy, cz]`` each training frame contributes
one box of ``cx x cy x cz`` voxels cut out of its full grid (the same voxel centres, the
same spacing), and the input volume and the target are computed at those voxels only. A
step of 8 frames on one core (measured): 6.7 s over full 80 x 80 x 20 grids (1.9 s of it the
input volumes, the rest the V2V net's forward and backward), 0.7 s over 32 x 32 x 20 crops. With
probability ``crop_near_root`` the crop is placed around a ground-truth root drawn at random
(its voxel within the middle half of the crop on each axis, uniformly), otherwise anywhere
in the grid, uniformly; a crop is clamped to lie inside the grid, and a side longer than the
grid's is the grid's. The root-centred crops also raise the share of positive voxels: over a
full grid a person's 200 mm Gaussian weighs as much as ~0.1 % of the voxels, and predicting 0
everywhere is nearly optimal for the MSE (mean squared target ~0.0014). Validation
(``val/centre_error_mm``) and detection always run on the full grid. Group norm is refused
with crops: it normalises over the volume, which the crop changes; batch norm in eval mode is
a fixed per-channel affine map and does not depend on the volume's extent.

Measured (one core, 12 epochs x 200 steps of 8 crops of fresh synthetic Shelf scenes, 33 min):
val/centre_error_mm 131 after the first epoch, 64 at best; on the bench's 100 synthetic test
scenes centre mAP 52.1 (AP@100 71.3, AP@150 84.9), where the full-grid recipe had 1.1 after 43
min. Detection at 80 x 80 x 20 takes ~0.4 s a frame.

Normalisation: VoxelPose's batch norm, measured on this CPU budget (3 epochs x 100 steps of 8
crops, 20 synthetic validation frames, full grids), learns several times slower than no
normalisation: val/loss 0.0016 and val/centre_error_mm 288 with it, 0.0002 and 101 without
(predicting 0 everywhere: ~0.0014). So ``norm="none"`` is the default here.

Detection (:meth:`VolumetricPersonDetector.detect`): the output volume is suppressed to its
local maxima by a ``(2 nms_voxels + 1)^3`` max-pool (VoxelPose: 3^3), the ``max_people``
highest are kept and those below ``threshold`` dropped. Each peak is then refined to sub-voxel
precision by a parabola through the logarithms of the peak's output and its two neighbours on
each axis (:func:`volume_peaks`). That is exact for a Gaussian peak such as the target, where a
soft-argmax over the 3^3 neighbourhood is not: the target's 200 mm Gaussian is wider than the
~100 mm voxels, so the weighted mean of the neighbourhood's centres pulls the estimate towards
the peak voxel (to ~1/6 of the true offset at half a voxel). An axis where a neighbour lies
outside the grid or is not positive keeps the voxel centre's coordinate.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch_geometric.data import Batch, Data

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.heatmaps import CENTRE_CHANNEL, NUM_CHANNELS
from mvgnn.data.transforms import GraphTransform
from mvgnn.geometry import BudgetError, check_budget
from mvgnn.models.base import FrameGraphModule
from mvgnn.models.crg import centre_target
from mvgnn.models.nets import build_net, net_config
from mvgnn.models.volumetric import fused_evidence
from mvgnn.nn.v2v import cube_grid
from mvgnn.skeletons import mid_hip

__all__ = [
    "INPUT_CHANNELS",
    "DetectorGrid",
    "Grids",
    "TrainingGrids",
    "VolumetricPersonDetector",
    "check_grid_budget",
    "grid_bins",
    "volume_peaks",
]

#: The choices of ``input_channels``: the centre channel alone, or all 16 evidence channels.
INPUT_CHANNELS = ("centre", "all")

# The distance (mm) val/centre_error_mm charges a root no detection comes closer to.
CENTRE_ERROR_CAP_MM = 500.0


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
        fit of the module docstring, and their scores ``[P]`` (the output at the peak voxel,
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
        probability ``crop_near_root``, else anywhere (module docstring)."""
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


class Grids(Data):
    """One frame's detector sample, a node per frame: ``volumes [1, C, Bx, By, Bz]``,
    ``target [1, Bx, By, Bz]``, ``space_center`` and ``space_size [1, 3]`` (mm), ground-truth
    ``roots [R, 3]`` (mm) with ``root_frame [R]`` (the frame's place in its batch: offset by
    one per frame when batched) and ``crop_start [1, 3]``."""

    def __inc__(self, key: str, value, *args, **kwargs):
        if key == "root_frame":
            return 1
        return super().__inc__(key, value, *args, **kwargs)


class TrainingGrids(GraphTransform):
    """A frame -> its detector sample (:class:`Grids`): the input volume of the whole grid,
    or for ``"train"`` with ``grid.train_crop`` set of a crop drawn from the generator given
    (:meth:`DetectorGrid.sample_crop`), and its target (:func:`centre_target` of the voxel
    centres, ``sigma_mm``)."""

    def __init__(self, stage: str, *, grid: DetectorGrid, sigma_mm: float):
        super().__init__(stage)
        self.grid, self.sigma_mm = grid, float(sigma_mm)

    def __call__(self, frame: Frame, generator: torch.Generator) -> Grids:
        grid = self.grid
        self.ground_truth(frame, grid.name)
        root = mid_hip(frame.poses.to(torch.float64), frame.pose_joints).reshape(-1, 3)
        cropped = self.training and grid.train_crop is not None
        crop = grid.sample_crop(frame, root, generator) if cropped else None
        volume = grid.volume(frame, crop)
        target = centre_target(grid.voxel_centres(frame, crop), root, self.sigma_mm)
        return Grids(
            volumes=volume[None],
            target=target.float().view(1, *volume.shape[1:]),
            space_center=torch.as_tensor(frame.space_center).float().reshape(1, 3),
            space_size=torch.as_tensor(frame.space_size).float().reshape(1, 3),
            roots=root.float(),
            root_frame=torch.zeros(root.shape[0], dtype=torch.long),
            crop_start=torch.tensor([[0, 0, 0] if crop is None else list(crop[0])]),
            num_nodes=1,
        )

    def collate(self, samples: Sequence[Grids]) -> Batch:
        shapes = [list(s.volumes.shape[2:]) for s in samples]
        for shape in shapes[1:]:
            if shape != shapes[0]:
                raise ValueError(
                    f"{self.grid.name}: frames of one batch need one grid shape, got "
                    f"{shapes[0]} and {shape} (capture boxes differ under voxel_mm)"
                )
        return super().collate(samples)


#: The detector's network when ``net`` is not given (CPU-sized; VoxelPose's CPN: widths
#: [32, 64, 128], a 7^3 front kernel, batch norm).
DEFAULT_NET = {"_target_": "mvgnn.nn.v2v.V2VNet", "widths": [16, 32], "front_kernel": 3,
               "norm": "none"}  # fmt: skip


class VolumetricPersonDetector(FrameGraphModule):
    """VoxelPose's CPN as a Lightning system (see the module docstring).

    Args:
        bins: voxel centres per axis ``[x, y, z]`` over the capture box (VoxelPose: 80, 80,
            20); each must be a multiple of the pooling factor ``2^(len(widths) - 1)``.
        voxel_mm: if set, a fixed voxel size (mm) instead: ``bins = ceil(space_size /
            voxel_mm)`` per axis, rounded up to the pooling factor (overrides ``bins``).
        input_channels: ``"all"`` (the 15 joint channels and the centre channel) or
            ``"centre"`` (the person-centre channel alone).
        net: the network, a config ``{_target_: mvgnn.nn.v2v.V2VNet, widths: [16, 32],
            front_kernel: 3, norm: none}`` built with the input channels (``in_channels``)
            and one output (``out_channels``); None: :data:`DEFAULT_NET`; without
            ``_target_``: settings over it. VoxelPose: widths 32, 64, 128, a 7^3 front
            kernel, ``norm: batch``; ``"none"`` is the default (see the module docstring),
            ``"group"`` is for full-grid training only.
        sigma_mm: the target's Gaussian width (mm) around each ground-truth root.
        max_people: at most this many detections per frame.
        threshold: detections whose output is below this are dropped.
        nms_voxels: the non-maximum suppression's half-width (voxels; 1: a 3^3 max-pool).
        train_crop: training crop ``[cx, cy, cz]`` (voxels; each a multiple of the pooling
            factor), see the module docstring; None: train on the full grid.
        crop_near_root: the share of training crops placed around a ground-truth root (the
            rest uniformly in the grid; frames without people always uniformly).
        optimizer: a partial ``torch.optim`` constructor (Hydra ``_partial_: true``);
            Adam(lr=1e-3) when omitted.
        lr_schedule: ``constant`` or ``cosine``
            (:attr:`~mvgnn.models.base.FrameGraphModule.lr_schedule`).
    """

    default_lr = 1e-3

    def __init__(
        self,
        bins: Sequence[int] = (80, 80, 20),
        voxel_mm: float | None = None,
        input_channels: str = "all",
        net: Mapping | None = None,
        sigma_mm: float = 200.0,
        max_people: int = 10,
        threshold: float = 0.3,
        nms_voxels: int = 1,
        train_crop: Sequence[int] | None = (32, 32, 20),
        crop_near_root: float = 0.8,
        optimizer: Callable | None = None,
        lr_schedule: str = "constant",
    ):
        super().__init__()
        name = type(self).__name__
        bins = [int(b) for b in torch.as_tensor(bins).reshape(-1)]
        voxel_mm = None if voxel_mm is None else float(voxel_mm)
        input_channels = str(input_channels)
        max_people, nms_voxels = int(max_people), int(nms_voxels)
        sigma_mm, threshold = float(sigma_mm), float(threshold)
        if train_crop is not None:
            train_crop = [int(c) for c in torch.as_tensor(train_crop).reshape(-1)]
        crop_near_root = float(crop_near_root)
        if voxel_mm is not None and not voxel_mm > 0:
            raise ValueError(f"{name}: voxel_mm {voxel_mm} must be a positive length (mm) or null")
        if input_channels not in INPUT_CHANNELS:
            raise ValueError(
                f"{name}: input_channels {input_channels!r} is not one of {INPUT_CHANNELS}"
            )
        if not sigma_mm > 0:
            raise ValueError(f"{name}: sigma_mm {sigma_mm} must be a positive length (mm)")
        if max_people < 1 or nms_voxels < 0:
            raise ValueError(
                f"{name}: need max_people >= 1 and nms_voxels >= 0, got {max_people}, {nms_voxels}"
            )
        if not 0 <= crop_near_root <= 1:
            raise ValueError(f"{name}: crop_near_root {crop_near_root} must be a share in [0, 1]")
        net = net_config(net, DEFAULT_NET, name)
        self.save_hyperparameters(ignore=["optimizer"])
        self._set_optimisation(optimizer, lr_schedule)
        self.net = build_net(net, name, in_channels=self.num_input_channels, out_channels=1)
        # The grid's checks need the network's pooling factor and norm.
        factor, widths = self.net.pooling_factor, self.net.widths
        if len(bins) != 3 or min(bins) < 2 or any(b % factor for b in bins):
            raise ValueError(
                f"{name}: bins {bins} must be three voxel counts [x, y, z], each >= 2 and a "
                f"multiple of {factor} (widths {widths} pool {len(widths) - 1} times)"
            )
        if train_crop is not None and (
            len(train_crop) != 3 or min(train_crop) < 1 or any(c % factor for c in train_crop)
        ):
            raise ValueError(
                f"{name}: train_crop {train_crop} must be null or three voxel counts [x, y, z], "
                f"each a positive multiple of {factor} (widths {widths} pool "
                f"{len(widths) - 1} times)"
            )
        group_norm = any(isinstance(m, nn.GroupNorm) for m in self.net.modules())
        if train_crop is not None and group_norm:
            raise ValueError(
                f"{name}: norm 'group' with train_crop {train_crop}: group norm normalises over "
                "the volume, so crops would not train the full-grid network; use 'none' or "
                "'batch', or train_crop null"
            )

    # --- the grid ----------------------------------------------------------------------------
    @property
    def num_input_channels(self) -> int:
        """``C``: 16 (``input_channels="all"``) or 1 (``"centre"``)."""
        return NUM_CHANNELS if self.hparams.input_channels == "all" else 1

    @property
    def grid(self) -> DetectorGrid:
        """This detector's grid settings (:class:`DetectorGrid`)."""
        hp = self.hparams
        return DetectorGrid(
            bins=hp.bins, voxel_mm=hp.voxel_mm, pooling_factor=self.net.pooling_factor,
            input_channels=hp.input_channels, train_crop=hp.train_crop,
            crop_near_root=hp.crop_near_root, name=type(self).__name__,
        )  # fmt: skip

    def bins_for(self, frame: Frame) -> list[int]:
        """The voxel centres per axis ``[Bx, By, Bz]`` of ``frame``'s capture box."""
        return self.grid.bins_for(frame)

    def num_voxels(self, frame: Frame) -> int:
        """How many voxels the detector evaluates for ``frame`` (``Bx By Bz``)."""
        return math.prod(self.bins_for(frame))

    def voxel_centres(self, frame: Frame, crop: Crop | None = None) -> Tensor:
        """:meth:`DetectorGrid.voxel_centres`."""
        return self.grid.voxel_centres(frame, crop)

    def sample_crop(
        self, frame: Frame, roots: Tensor, generator: torch.Generator | None = None
    ) -> Crop:
        """:meth:`DetectorGrid.sample_crop`."""
        return self.grid.sample_crop(frame, roots, generator)

    def volume(
        self, frame: Frame, crop: Crop | None = None, *, source: FeatureSource | None = None
    ) -> Tensor:
        """:meth:`DetectorGrid.volume`."""
        return self.grid.volume(frame, crop, source=source)

    def forward(self, volumes: Tensor) -> Tensor:
        """Root likelihoods ``[B, Bx, By, Bz]`` (raw, sigmoid-free) of input volumes
        ``[B, C, Bx, By, Bz]``."""
        return self.net(volumes)[:, 0]

    # --- batches -----------------------------------------------------------------------------
    def graph_transform(self, stage: str) -> TrainingGrids:
        """The frame -> input volume and target transform (:class:`TrainingGrids`): random
        crops for ``"train"`` with ``train_crop`` set, full grids otherwise."""
        return TrainingGrids(stage, grid=self.grid, sigma_mm=self.hparams.sigma_mm)

    # --- training ----------------------------------------------------------------------------
    def _step(self, batch: dict[str, Tensor], stage: str) -> Tensor:
        output = self(batch["volumes"])
        loss = F.mse_loss(output, batch["target"])
        size = int(output.shape[0])
        self.log(f"{stage}/loss", loss, batch_size=size, prog_bar=True)
        if stage != "train":
            error = self._centre_error(output, batch)
            if error is not None:
                self.log(f"{stage}/centre_error_mm", error, batch_size=size, prog_bar=True)
        return loss

    def _centre_error(self, output: Tensor, batch: dict[str, Tensor]) -> Tensor | None:
        """Mean over the ground-truth roots of the distance (mm) to the nearest detection,
        capped at :data:`CENTRE_ERROR_CAP_MM` (also charged where a frame has none)."""
        if batch["roots"].shape[0] == 0:
            return None
        errors = []
        for i in range(output.shape[0]):
            truth = batch["roots"][batch["root_frame"] == i].double().cpu()
            if truth.shape[0] == 0:
                continue
            found, _ = self._peaks(output[i], batch["space_center"][i], batch["space_size"][i])
            if found.shape[0] == 0:
                errors.append(torch.full((truth.shape[0],), CENTRE_ERROR_CAP_MM))
            else:
                nearest = torch.cdist(truth, found).min(dim=1).values
                errors.append(nearest.clamp(max=CENTRE_ERROR_CAP_MM))
        return torch.cat(errors).mean().float()

    def _peaks(self, output: Tensor, space_center: Tensor, space_size: Tensor):
        hp = self.hparams
        return volume_peaks(
            output, space_center, space_size, max_people=hp.max_people,
            threshold=hp.threshold, nms_voxels=hp.nms_voxels,
        )  # fmt: skip

    # --- inference ---------------------------------------------------------------------------
    @torch.inference_mode()
    def detect(self, frame: Frame, *, source: FeatureSource | None = None) -> tuple[Tensor, Tensor]:
        """Person centres ``[P, 3]`` (mm, the frame's camera dtype) and their scores ``[P]``
        (the raw output at the peak voxel), highest first: build the volume, run the network,
        non-maximum suppression, top ``max_people``, ``threshold``, sub-voxel refinement
        (module docstring). Runs in eval mode (and restores the previous mode). ``source``:
        the frame's evidence features where the caller has them (as :meth:`volume`)."""
        was_training = self.training
        self.eval()
        try:
            output = self(self.volume(frame, source=source)[None].to(self.device))[0]
        finally:
            self.train(was_training)
        centres, scores = self._peaks(output.cpu(), frame.space_center, frame.space_size)
        return centres.to(frame.cameras.dtype), scores.float()
