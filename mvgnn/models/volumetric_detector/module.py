"""The volumetric detector as a Lightning system: :class:`VolumetricPersonDetector` (its
settings and their checks, the loss and val/centre_error_mm, and the detection of a frame's
person centres, :meth:`VolumetricPersonDetector.detect`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.heatmaps import NUM_CHANNELS
from mvgnn.models.base import FrameGraphModule
from mvgnn.models.nets import build_net, net_config
from mvgnn.models.volumetric_detector.graphs import TrainingGrids
from mvgnn.models.volumetric_detector.grid import INPUT_CHANNELS, Crop, DetectorGrid, volume_peaks

__all__ = ["CENTRE_ERROR_CAP_MM", "DEFAULT_NET", "VolumetricPersonDetector"]

# The distance (mm) val/centre_error_mm charges a root no detection comes closer to.
CENTRE_ERROR_CAP_MM = 500.0

#: The detector's network when ``net`` is not given (CPU-sized; VoxelPose's CPN: widths
#: [32, 64, 128], a 7^3 front kernel, batch norm).
DEFAULT_NET = {"_target_": "mvgnn.nn.v2v.V2VNet", "widths": [16, 32], "front_kernel": 3,
               "norm": "none"}  # fmt: skip


class VolumetricPersonDetector(FrameGraphModule):
    """VoxelPose's CPN as a Lightning system (see the package docstring).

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
            kernel, ``norm: batch``; ``"none"`` is the default (see the package docstring),
            ``"group"`` is for full-grid training only.
        sigma_mm: the target's Gaussian width (mm) around each ground-truth root.
        max_people: at most this many detections per frame.
        threshold: detections whose output is below this are dropped.
        nms_voxels: the non-maximum suppression's half-width (voxels; 1: a 3^3 max-pool).
        train_crop: training crop ``[cx, cy, cz]`` (voxels; each a multiple of the pooling
            factor), see the package docstring; None: train on the full grid.
        crop_near_root: the share of training crops placed around a ground-truth root (the
            rest uniformly in the grid; frames without people always uniformly).
        optimizer, lr_schedule: see :class:`~mvgnn.models.base.FrameGraphModule`; by default
            Adam(lr=1e-3) at a constant rate.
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
        (package docstring). Runs in eval mode (and restores the previous mode). ``source``:
        the frame's evidence features where the caller has them (as :meth:`volume`)."""
        was_training = self.training
        self.eval()
        try:
            output = self(self.volume(frame, source=source)[None].to(self.device))[0]
        finally:
            self.train(was_training)
        centres, scores = self._peaks(output.cpu(), frame.space_center, frame.space_size)
        return centres.to(frame.cameras.dtype), scores.float()
