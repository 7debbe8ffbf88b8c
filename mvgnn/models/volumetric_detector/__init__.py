"""The volumetric person detector: VoxelPose's cuboid proposal network (CPN), image-free.

The baseline CRG is compared with (Table 3). The frame's whole capture box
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
same spacing), and the input volume and the target are computed at those voxels only: a
step costs about a tenth of a full-grid one (``experiments/results/volumetric_detector.md``).
With probability ``crop_near_root`` the crop is placed around a ground-truth root drawn at random
(its voxel within the middle half of the crop on each axis, uniformly), otherwise anywhere
in the grid, uniformly; a crop is clamped to lie inside the grid, and a side longer than the
grid's is the grid's. The root-centred crops also raise the share of positive voxels: over a
full grid a person's 200 mm Gaussian weighs as much as ~0.1 % of the voxels, and predicting 0
everywhere is nearly optimal for the MSE (mean squared target ~0.0014). Validation
(``val/centre_error_mm``) and detection always run on the full grid. Group norm is refused
with crops: it normalises over the volume, which the crop changes; batch norm in eval mode is
a fixed per-channel affine map and does not depend on the volume's extent.

The detector's training curves, accuracy and speed on this CPU budget are in
``experiments/results/volumetric_detector.md``.

Normalisation: VoxelPose's batch norm learns several times slower than none on this CPU
budget (the measurement is in the results file above), so ``norm="none"`` is the default.

Detection (:meth:`VolumetricPersonDetector.detect`): the output volume is suppressed to its
local maxima by a ``(2 nms_voxels + 1)^3`` max-pool (VoxelPose: 3^3), the ``max_people``
highest are kept and those below ``threshold`` dropped. Each peak is then refined to sub-voxel
precision by a parabola through the logarithms of the peak's output and its two neighbours on
each axis (:func:`volume_peaks`). That is exact for a Gaussian peak such as the target, where a
soft-argmax over the 3^3 neighbourhood is not: the target's 200 mm Gaussian is wider than the
~100 mm voxels, so the weighted mean of the neighbourhood's centres pulls the estimate towards
the peak voxel (to ~1/6 of the true offset at half a voxel). An axis where a neighbour lies
outside the grid or is not positive keeps the voxel centre's coordinate.

The package's rooms: :mod:`~mvgnn.models.volumetric_detector.grid` (the voxel grid, its
budget, crops and input volume, and the peaks: :class:`DetectorGrid`, :func:`volume_peaks`),
:mod:`~mvgnn.models.volumetric_detector.graphs` (a frame's sample and the training
transform: :class:`Grids`, :class:`TrainingGrids`) and
:mod:`~mvgnn.models.volumetric_detector.module` (:class:`VolumetricPersonDetector`).
"""

from mvgnn.models.volumetric_detector.graphs import Grids, TrainingGrids
from mvgnn.models.volumetric_detector.grid import (
    GRID_BYTES_PER_VIEW,
    GRID_BYTES_PER_VOXEL,
    INPUT_CHANNELS,
    Crop,
    DetectorGrid,
    check_grid_budget,
    grid_bins,
    volume_peaks,
)
from mvgnn.models.volumetric_detector.module import (
    CENTRE_ERROR_CAP_MM,
    DEFAULT_NET,
    VolumetricPersonDetector,
)

__all__ = [
    "CENTRE_ERROR_CAP_MM",
    "DEFAULT_NET",
    "GRID_BYTES_PER_VIEW",
    "GRID_BYTES_PER_VOXEL",
    "INPUT_CHANNELS",
    "Crop",
    "DetectorGrid",
    "Grids",
    "TrainingGrids",
    "VolumetricPersonDetector",
    "check_grid_budget",
    "grid_bins",
    "volume_peaks",
]
