"""The volumetric initial-pose regressor: VoxelPose's pose regression network (PRN), image-free.

For each person centre, a cube of ``cube_size`` mm (VoxelPose: 2000 mm on each side) centred
there is cut into ``bins`` voxel centres per axis (:func:`~mvgnn.nn.v2v.cube_grid`: the
lattice from ``-size / 2`` to ``+size / 2`` inclusive). Each voxel centre is projected into
every view and the 15 joint channels of the evidence heatmaps
(:func:`~mvgnn.models.descriptors.frame_features`, the models' fixed-sigma source) are read
there; the input volume is, per voxel and channel, the mean over the views that see the voxel
(in front of the camera and inside the image). Views that do not see it are left out of the
mean (not averaged in as zeros); a voxel no view sees reads 0. A
:class:`~mvgnn.nn.v2v.V2VNet` maps the ``[15, D, D, D]`` volume to one volume per joint and a
soft-argmax over each gives the joint: ``[P, 15, 3]`` mm in canonical15.

Training is image-free, on synthetic frames: one cube per ground-truth person, centred at its
root (``mid_hip``) moved by N(0, ``centre_jitter^2``) mm per axis (the error of a centre
proposal), and an L1 loss to the ground-truth joints (mm): :class:`TrainingCubes`, the
dataset transform, draws the jitter from the generator the data side seeds per (seed,
epoch, index); validation cubes are those of epoch 0, so that epochs compare like with like.

:meth:`VolumetricPoseModule.estimate` is the initial-pose estimator interface of
:mod:`mvgnn.models.initial_pose` (``estimator(frame, centres) -> InitialPoses``). Its
per-joint confidence is the *fused evidence at the predicted joint*: the joint's own heatmap
channel read at the joint's projection in each view, averaged over the views that see it
(0 where none does), the input volume's value evaluated exactly at the predicted point rather
than at a voxel centre. It lies in [0, 1] because the heatmaps do.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import torch
from torch import Tensor
from torch_geometric.data import Data

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.heatmaps import CENTRE_CHANNEL
from mvgnn.data.transforms import GraphTransform
from mvgnn.geometry import in_image, project
from mvgnn.models.base import FrameGraphModule
from mvgnn.models.descriptors import frame_features
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.models.nets import build_net, net_config
from mvgnn.nn.v2v import cube_grid, soft_argmax_3d
from mvgnn.skeletons import get_skeleton, mid_hip

__all__ = [
    "Cubes",
    "TrainingCubes",
    "VolumetricPoseModule",
    "cube_volumes",
    "evidence_at_points",
    "fused_evidence",
]

# The joint channels of the evidence heatmaps: all before the person-centre channel.
NUM_JOINTS = CENTRE_CHANNEL


def fused_evidence(
    frame: Frame,
    points: Tensor,
    *,
    with_centre: bool = False,
    source: FeatureSource | None = None,
) -> tuple[Tensor, Tensor]:
    """The 15 joint heatmap channels at ``points [N, 3]`` (mm), averaged over the views that
    see each point, ``[N, 15]`` in [0, 1] (0 for a point no view sees; ``with_centre``: the
    person-centre channel too, ``[N, 16]``), and how many views see each point, ``[N]`` long.

    A view sees a point when the point lies in front of its camera and projects inside its
    image (within the outer edges of the border pixels, as the heatmaps define it).
    ``source``: the frame's :func:`~mvgnn.models.descriptors.frame_features` where the
    caller has them (default: built here).
    """
    points = torch.as_tensor(points, dtype=frame.cameras.dtype).reshape(-1, 3)
    pixels, depth = project(points, frame.cameras, return_depth=True)  # [V, N, 2], [V, N]
    seen = in_image(pixels, depth, frame.cameras.image_size)
    # A point on a camera's plane has no finite pixel; it is unseen and must read 0, not NaN.
    pixels = torch.where(seen[..., None], pixels, torch.zeros_like(pixels))
    source = frame_features(frame) if source is None else source
    values = source.sample(pixels)  # [V, N, 16]
    if not with_centre:
        values = values[..., :NUM_JOINTS]
    values = torch.where(seen[..., None], values, torch.zeros_like(values))
    views = seen.sum(dim=0)
    return values.sum(dim=0) / views.clamp_min(1).to(values.dtype)[:, None], views


def evidence_at_points(frame: Frame, points: Tensor) -> Tensor:
    """The mean over the views that see them of the 15 joint channels at ``points [N, 3]``
    (mm): ``[N, 15]`` (see :func:`fused_evidence`)."""
    return fused_evidence(frame, points)[0]


def cube_volumes(
    frame: Frame, centres: Tensor, offsets: Tensor, bins: int, visibility_channel: bool
) -> Tensor:
    """The fused input volumes ``[P, C, D, D, D]`` (float32, indexed ``[x, y, z]``, ``D =
    bins``) of cubes centred at ``centres [P, 3]`` (mm), ``offsets [D^3, 3]`` their voxel
    centres relative to the cube's centre (:func:`~mvgnn.nn.v2v.cube_grid`): the 15 joint
    channels, then (with ``visibility_channel``) the fraction of the views that see each
    voxel."""
    if get_skeleton(frame.evidence.joints).num_joints != NUM_JOINTS:
        raise ValueError(
            f"VolumetricPoseModule: frame.evidence.joints {frame.evidence.joints!r} is not "
            "a 15-joint (canonical15) skeleton"
        )
    centres = torch.as_tensor(centres, dtype=torch.float64).reshape(-1, 3)
    offsets = offsets.to("cpu", torch.float64)
    points = (centres[:, None, :] + offsets[None]).reshape(-1, 3)
    fused, views = fused_evidence(frame, points)  # [P D^3, 15], [P D^3]
    if visibility_channel:
        fused = torch.cat([fused, views[:, None].to(fused.dtype) / frame.num_views], dim=1)
    channels = NUM_JOINTS + int(visibility_channel)
    return fused.float().view(-1, bins, bins, bins, channels).permute(0, 4, 1, 2, 3).contiguous()


class Cubes(Data):
    """One frame's training cubes: ``volumes [P, C, D, D, D]``, ``centres [P, 3]`` and
    ``target [P, 15, 3]`` (mm), a node per cube; batched along the cubes (``batch["volumes"]``
    of a batch is ``[B, C, D, D, D]``)."""


class TrainingCubes(GraphTransform):
    """A frame -> one cube per ground-truth person (:class:`Cubes`), centred at its root
    moved by N(0, ``centre_jitter``^2) mm per axis from the generator given; ``offsets``,
    ``bins``, ``visibility_channel`` as :func:`cube_volumes` takes them."""

    def __init__(self, stage: str, *, offsets: Tensor, bins: int, visibility_channel: bool,
                 centre_jitter: float):  # fmt: skip
        super().__init__(stage)
        self.offsets = offsets.detach().to("cpu", torch.float64)
        self.bins, self.visibility_channel = int(bins), bool(visibility_channel)
        self.centre_jitter = float(centre_jitter)

    def __call__(self, frame: Frame, generator: torch.Generator) -> Cubes:
        self.ground_truth(frame, "VolumetricPoseModule", evidence_joints=True)
        poses = frame.poses.to(torch.float64)
        roots = mid_hip(poses, frame.pose_joints).reshape(-1, 3)
        noise = torch.randn(roots.shape, generator=generator, dtype=torch.float64)
        centre = roots + self.centre_jitter * noise
        volumes = cube_volumes(frame, centre, self.offsets, self.bins, self.visibility_channel)
        target = poses.float().reshape(-1, NUM_JOINTS, 3)
        return Cubes(volumes=volumes, centres=centre.float(), target=target,
                     num_nodes=int(roots.shape[0]))  # fmt: skip


#: The volumetric regressor's network when ``net`` is not given (CPU-sized; VoxelPose's PRN:
#: widths [32, 64, 128] and a 7^3 front kernel).
DEFAULT_NET = {"_target_": "mvgnn.nn.v2v.V2VNet", "widths": [16, 32, 64], "front_kernel": 3,
               "norm": "batch"}  # fmt: skip


class VolumetricPoseModule(FrameGraphModule):
    """VoxelPose's PRN as a Lightning system (see the module docstring).

    Args:
        bins: voxel centres per axis of the cube (VoxelPose: 64; the paper also 32). Must
            be divisible by the network's pooling factor ``2^(len(widths) - 1)``.
        cube_size: the cube's extent (mm), one value or ``[x, y, z]``.
        net: the network, a config ``{_target_: mvgnn.nn.v2v.V2VNet, widths: [16, 32, 64],
            front_kernel: 3, norm: batch}`` (VoxelPose: a 7^3 front kernel) built with the
            input channels (``in_channels``) and one output per joint (``out_channels``);
            None: :data:`DEFAULT_NET`; without ``_target_``: settings over it.
        softmax_beta: inverse temperature of the soft-argmax (VoxelPose: 100).
        centre_jitter: spread (mm per axis) of the training cube's centre around the root.
        visibility_channel: also give the network, as a 16th input channel, the fraction of
            the views that see each voxel. The masked mean alone cannot tell one view's
            strong response from several views agreeing, and in a rig whose views each see
            part of the space (Shelf) the voxels seen by one view hold the highest means.
        optimizer, lr_schedule: see :class:`~mvgnn.models.base.FrameGraphModule`; by default
            Adam(lr=1e-3) at a constant rate.
    """

    default_lr = 1e-3

    def __init__(
        self,
        bins: int = 16,
        cube_size: float | Sequence[float] = 2000.0,
        net: Mapping | None = None,
        softmax_beta: float = 1.0,
        centre_jitter: float = 75.0,
        visibility_channel: bool = False,
        optimizer: Callable | None = None,
        lr_schedule: str = "constant",
    ):
        super().__init__()
        cube_size = [float(s) for s in torch.as_tensor(cube_size).reshape(-1)]
        cube_size = cube_size * 3 if len(cube_size) == 1 else cube_size
        bins = int(bins)
        softmax_beta, centre_jitter = float(softmax_beta), float(centre_jitter)
        visibility_channel = bool(visibility_channel)
        if len(cube_size) != 3 or min(cube_size) <= 0:
            raise ValueError(
                f"VolumetricPoseModule: cube_size {cube_size} must be one or three positive "
                "lengths (mm)"
            )
        if centre_jitter < 0 or softmax_beta <= 0:
            raise ValueError(
                f"VolumetricPoseModule: need centre_jitter >= 0 mm and softmax_beta > 0, got "
                f"{centre_jitter}, {softmax_beta}"
            )
        net = net_config(net, DEFAULT_NET, "VolumetricPoseModule")
        self.save_hyperparameters(ignore=["optimizer"])
        self._set_optimisation(optimizer, lr_schedule)
        self.net = build_net(
            net, "VolumetricPoseModule", in_channels=self.input_channels, out_channels=NUM_JOINTS
        )
        factor, widths = self.net.pooling_factor, self.net.widths
        if bins < 2 or bins % factor:
            raise ValueError(
                f"VolumetricPoseModule: bins {bins} must be a multiple of {factor} (widths "
                f"{widths} pool {len(widths) - 1} times) and at least 2"
            )
        # Voxel centres relative to the cube's centre, float64 for building the volumes.
        self.register_buffer("offsets", cube_grid(bins, cube_size, dtype=torch.float64),
                             persistent=False)  # fmt: skip

    # --- volumes -----------------------------------------------------------------------------
    @property
    def input_channels(self) -> int:
        """``C``: the 15 fused joint channels, plus the visibility channel if enabled."""
        return NUM_JOINTS + int(self.hparams.visibility_channel)

    def volumes(self, frame: Frame, centres: Tensor) -> Tensor:
        """The fused input volumes ``[P, C, D, D, D]`` (float32, indexed ``[x, y, z]``) of
        cubes centred at ``centres [P, 3]`` (mm): the 15 joint channels, then (with
        ``visibility_channel``) the fraction of the views that see each voxel."""
        return cube_volumes(
            frame, centres, self.offsets, int(self.hparams.bins), self.hparams.visibility_channel
        )

    def forward(self, volumes: Tensor, centres: Tensor) -> Tensor:
        """Joints ``[B, 15, 3]`` (mm) from input volumes ``[B, 15, D, D, D]`` of cubes centred
        at ``centres [B, 3]`` (mm)."""
        offsets = self.offsets.to(volumes.dtype)
        relative = soft_argmax_3d(self.net(volumes), offsets, self.hparams.softmax_beta)
        return centres.to(volumes.dtype)[:, None, :] + relative

    # --- batches -----------------------------------------------------------------------------
    def graph_transform(self, stage: str) -> TrainingCubes:
        """The frame -> training cubes transform (:class:`TrainingCubes`)."""
        hp = self.hparams
        return TrainingCubes(
            stage, offsets=self.offsets, bins=int(hp.bins),
            visibility_channel=hp.visibility_channel, centre_jitter=hp.centre_jitter,
        )  # fmt: skip

    # --- training ----------------------------------------------------------------------------
    def _step(self, batch: dict[str, Tensor], stage: str) -> Tensor | None:
        people = int(batch["target"].shape[0])
        if people == 0:  # no person in any frame of the batch: nothing to learn, skip the step
            return None
        predicted = self(batch["volumes"], batch["centres"])
        error = predicted - batch["target"]
        loss = error.abs().mean()
        mpjpe = error.detach().norm(dim=-1).mean()
        self.log(f"{stage}/loss", loss, batch_size=people, prog_bar=True)
        self.log(f"{stage}/mpjpe_mm", mpjpe, batch_size=people, prog_bar=stage != "train")
        return loss

    # --- inference ---------------------------------------------------------------------------
    @torch.inference_mode()
    def estimate(self, frame: Frame, centres: Tensor, chunk: int = 16) -> InitialPoses:
        """Initial poses ``[P, 15, 3]`` (mm, ``frame.evidence.joints``, frame's camera dtype)
        of the people at ``centres [P, 3]`` (mm), ``chunk`` cubes per network call, with the
        per-joint confidence ``[P, 15]``: the fused evidence at the predicted joint (module
        docstring). Runs in eval mode (and restores the previous mode)."""
        dtype = frame.cameras.dtype
        centres = torch.as_tensor(centres, dtype=torch.float64).reshape(-1, 3)
        if centres.shape[0] == 0:
            return InitialPoses(
                torch.zeros(0, NUM_JOINTS, 3, dtype=dtype), torch.zeros(0, NUM_JOINTS, dtype=dtype)
            )
        was_training = self.training
        self.eval()
        try:
            poses = []
            for start in range(0, centres.shape[0], chunk):
                part = centres[start : start + chunk]
                volumes = self.volumes(frame, part).to(self.device)
                poses.append(self(volumes, part.float().to(self.device)).cpu())
        finally:
            self.train(was_training)
        poses = torch.cat(poses).to(dtype)
        fused = evidence_at_points(frame, poses.reshape(-1, 3)).view(-1, NUM_JOINTS, NUM_JOINTS)
        confidence = torch.diagonal(fused, dim1=1, dim2=2)  # joint j's own channel
        return InitialPoses(poses, confidence.clamp(0, 1).to(dtype))
