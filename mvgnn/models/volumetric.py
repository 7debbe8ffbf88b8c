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
proposal), and an L1 loss to the ground-truth joints (mm). Validation cubes are jittered by
a generator seeded with the frame index, so that epochs compare like with like.

:meth:`VolumetricPoseModule.estimate` is the initial-pose estimator interface of
:mod:`mvgnn.models.initial_pose` (``estimator(frame, centres) -> InitialPoses``). Its
per-joint confidence is the *fused evidence at the predicted joint*: the joint's own heatmap
channel read at the joint's projection in each view, averaged over the views that see it
(0 where none does), the input volume's value evaluated exactly at the predicted point rather
than at a voxel centre. It lies in [0, 1] because the heatmaps do.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.heatmaps import CENTRE_CHANNEL
from mvgnn.geometry import in_image, project
from mvgnn.models.base import FrameGraphModule
from mvgnn.models.descriptors import frame_features
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.nn.v2v import NORMS, V2VNet, cube_grid, soft_argmax_3d
from mvgnn.skeletons import get_skeleton, mid_hip

__all__ = ["VolumetricPoseModule", "evidence_at_points", "fused_evidence"]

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


class VolumetricPoseModule(FrameGraphModule):
    """VoxelPose's PRN as a Lightning system (see the module docstring).

    Args:
        bins: voxel centres per axis of the cube (VoxelPose: 64; the paper also 32). Must
            be divisible by the network's pooling factor ``2^(len(widths) - 1)``.
        cube_size: the cube's extent (mm), one value or ``[x, y, z]``.
        widths: :class:`~mvgnn.nn.v2v.V2VNet` channels per resolution.
        front_kernel: kernel of its first convolution (VoxelPose: 7).
        norm: its normalisation, ``"batch"`` (VoxelPose), ``"group"`` or ``"none"``.
        softmax_beta: inverse temperature of the soft-argmax (VoxelPose: 100).
        centre_jitter: spread (mm per axis) of the training cube's centre around the root.
        visibility_channel: also give the network, as a 16th input channel, the fraction of
            the views that see each voxel. The masked mean alone cannot tell one view's
            strong response from several views agreeing, and in a rig whose views each see
            part of the space (Shelf) the voxels seen by one view hold the highest means.
        optimizer: a partial ``torch.optim`` constructor (Hydra ``_partial_: true``);
            Adam(lr=1e-3) when omitted.
        lr_schedule: ``constant`` or ``cosine``
            (:attr:`~mvgnn.models.base.FrameGraphModule.lr_schedule`).
    """

    default_lr = 1e-3

    def __init__(
        self,
        bins: int = 16,
        cube_size: float | Sequence[float] = 2000.0,
        widths: Sequence[int] = (16, 32, 64),
        front_kernel: int = 3,
        norm: str = "batch",
        softmax_beta: float = 1.0,
        centre_jitter: float = 75.0,
        visibility_channel: bool = False,
        optimizer: Callable | None = None,
        lr_schedule: str = "constant",
    ):
        super().__init__()
        cube_size = [float(s) for s in torch.as_tensor(cube_size).reshape(-1)]
        cube_size = cube_size * 3 if len(cube_size) == 1 else cube_size
        widths = [int(w) for w in widths]
        bins, front_kernel, norm = int(bins), int(front_kernel), str(norm)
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
        if norm not in NORMS:
            raise ValueError(f"VolumetricPoseModule: norm {norm!r} is not one of {NORMS}")
        factor = 2 ** (len(widths) - 1)
        if bins < 2 or bins % factor:
            raise ValueError(
                f"VolumetricPoseModule: bins {bins} must be a multiple of {factor} (widths "
                f"{widths} pool {len(widths) - 1} times) and at least 2"
            )
        self.save_hyperparameters(ignore=["optimizer"])
        self._set_lr_schedule(lr_schedule)
        self.optimizer_factory = optimizer
        self.net = V2VNet(self.input_channels, NUM_JOINTS, widths, front_kernel, norm)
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
        if get_skeleton(frame.evidence.joints).num_joints != NUM_JOINTS:
            raise ValueError(
                f"VolumetricPoseModule: frame.evidence.joints {frame.evidence.joints!r} is not "
                "a 15-joint (canonical15) skeleton"
            )
        centres = torch.as_tensor(centres, dtype=torch.float64).reshape(-1, 3)
        offsets = self.offsets.to("cpu", torch.float64)
        points = (centres[:, None, :] + offsets[None]).reshape(-1, 3)
        fused, views = fused_evidence(frame, points)  # [P D^3, 15], [P D^3]
        if self.hparams.visibility_channel:
            fused = torch.cat([fused, views[:, None].to(fused.dtype) / frame.num_views], dim=1)
        d = int(self.hparams.bins)
        channels = self.input_channels
        return fused.float().view(-1, d, d, d, channels).permute(0, 4, 1, 2, 3).contiguous()

    def forward(self, volumes: Tensor, centres: Tensor) -> Tensor:
        """Joints ``[B, 15, 3]`` (mm) from input volumes ``[B, 15, D, D, D]`` of cubes centred
        at ``centres [B, 3]`` (mm)."""
        offsets = self.offsets.to(volumes.dtype)
        relative = soft_argmax_3d(self.net(volumes), offsets, self.hparams.softmax_beta)
        return centres.to(volumes.dtype)[:, None, :] + relative

    # --- batches -----------------------------------------------------------------------------
    def frames_to_batch(self, frames: Sequence[Frame], *, training: bool) -> dict[str, Tensor]:
        """One cube per ground-truth person of each frame, centred at its jittered root:
        ``volumes [B, 15, D, D, D]``, ``centres [B, 3]`` and ``target [B, 15, 3]`` (mm)."""
        volumes, centres, targets = [], [], []
        jitter = float(self.hparams.centre_jitter)
        for frame in frames:
            if frame.poses is None:
                raise ValueError(
                    f"VolumetricPoseModule: frame {frame.index} of {frame.source!r} has no "
                    "ground-truth poses to train on"
                )
            if frame.pose_joints != frame.evidence.joints:
                raise ValueError(
                    f"VolumetricPoseModule: frame.pose_joints {frame.pose_joints!r} differs "
                    f"from frame.evidence.joints {frame.evidence.joints!r}; training needs "
                    "ground truth in the evidence's skeleton"
                )
            poses = frame.poses.to(torch.float64)
            if poses.shape[0] == 0:
                continue
            roots = mid_hip(poses, frame.pose_joints)
            generator = None if training else torch.Generator().manual_seed(int(frame.index))
            noise = torch.randn(roots.shape, generator=generator, dtype=torch.float64)
            centre = roots + jitter * noise
            volumes.append(self.volumes(frame, centre))
            centres.append(centre.float())
            targets.append(poses.float())
        if not volumes:
            d = int(self.hparams.bins)
            return {
                "volumes": torch.zeros(0, self.input_channels, d, d, d),
                "centres": torch.zeros(0, 3),
                "target": torch.zeros(0, NUM_JOINTS, 3),
            }
        return {
            "volumes": torch.cat(volumes),
            "centres": torch.cat(centres),
            "target": torch.cat(targets),
        }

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
