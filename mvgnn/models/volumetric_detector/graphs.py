"""The volumetric detector's data side: a frame's sample (:class:`Grids`: the input volume,
its target and the ground-truth roots) and the training transform that makes it
(:class:`TrainingGrids`: full grids, or crops for training)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch_geometric.data import Batch, Data

from mvgnn.data.frame import Frame
from mvgnn.data.transforms import GraphTransform
from mvgnn.models.crg import centre_target
from mvgnn.models.volumetric_detector.grid import DetectorGrid
from mvgnn.skeletons import mid_hip

__all__ = ["Grids", "TrainingGrids"]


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
