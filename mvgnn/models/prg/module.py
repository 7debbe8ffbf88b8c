"""PRG as a Lightning system: :class:`PRGModule` (the loss, its logs, the optimiser, and the
refinement of a frame's people, :meth:`PRGModule.refine`) and its output,
:class:`RefinedPoses`."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn
from torch_geometric.data import Batch

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.graphs import PoseGraphs, count
from mvgnn.data.heatmaps import NUM_CHANNELS
from mvgnn.models.base import FrameGraphModule
from mvgnn.models.descriptors import ring_offsets
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.models.nets import build_net, net_config
from mvgnn.models.prg.graphs import (
    TrainingPoses,
    initial_pose_graphs,
    joint_height_template,
    limb_length_template,
)
from mvgnn.skeletons import get_skeleton

__all__ = ["DEFAULT_NET", "PRGModule", "RefinedPoses"]

#: PRG's network when ``net`` is not given (:class:`PRGNet`'s defaults).
DEFAULT_NET = {
    "_target_": "mvgnn.models.prg.PRGNet", "hidden_channels": 64, "visual_embed": 64,
    "joint_embed": 16, "coord_embed": 16, "prior_embed": 8, "camera_embed": 16,
    "cross_layers": 2, "skeleton_layers": 3, "head_hidden": 64,
}  # fmt: skip


@dataclass
class RefinedPoses:
    """PRG's output for ``P`` people: ``poses [P, J, 3]`` (mm), ``joint_confidence [P, J]``
    and ``person_confidence [P]`` in [0, 1], and the ``initial [P, J, 3]`` poses it refined
    (missing joints filled by :func:`fill_missing_joints`)."""

    poses: Tensor
    joint_confidence: Tensor
    person_confidence: Tensor
    initial: Tensor


# --- the Lightning system -------------------------------------------------------------------
class PRGModule(FrameGraphModule):
    """PRG as a Lightning system (see the module docstring).

    Args:
        net: the network, a config ``{_target_: mvgnn.models.prg.PRGNet, hidden_channels:
            64, ...}`` built with the visual input width (``visual_channels``) and the
            skeleton's ``num_joints``; None: :data:`DEFAULT_NET`; without ``_target_``:
            settings over it. Its ``prior_embed`` and ``camera_embed`` (0: off) switch the
            two inputs beyond the paper (module docstring).
        descriptor_radii_px, descriptor_directions: the visual feature is the evidence
            heatmap (16 channels) at the projection and at ``directions`` points on each ring
            of these radii (px).
        initial_estimator: the estimator of the initial poses, a spec of
            :func:`mvgnn.models.estimators.build_estimator` (``{"name": "triangulation"}``,
            ``{"name": "volumetric", "checkpoint": ...}``, ...).
        centre_jitter: the training centres are the ground-truth roots moved by N(0, this^2)
            mm per axis (the error of a proposal).
        pose_jitter: more N(0, this^2) mm per axis on each initial joint in training (the
            official code's jitter; 0: off).
        false_proposals: per training frame, this many centres drawn in the capture space at
            least 1 m from everyone: their poses teach the confidence head to say no.
        offset_scale: mm per unit of the offset head (the L1 loss is in these units).
        confidence_sigma: a joint's confidence target is ``exp(-d^2 / (2 sigma^2))`` of the
            refined joint's error ``d`` (mm); 0 for a false proposal.
        confidence_weight: weight of the confidence loss against the offset loss.
        person_threshold: at inference, people whose mean joint confidence is below this are
            dropped (``None``: keep everyone).
        optimizer, lr_schedule: see :class:`~mvgnn.models.base.FrameGraphModule`; by default
            Adam(lr=5e-5) (the paper's) at a constant rate.
        ray_fill: not in the paper. A joint the estimator could not triangulate that one view
            sees starts on that view's ray (a limb's length from a found neighbour) instead of
            at its nearest found joint (:func:`~mvgnn.models.prg.fill_missing_joints`).
    """

    default_lr = 5e-5

    def __init__(
        self,
        net: Mapping | None = None,
        descriptor_radii_px: Sequence[float] = (8.0, 16.0, 32.0),
        descriptor_directions: int = 8,
        initial_estimator: Mapping | None = None,
        centre_jitter: float = 50.0,
        pose_jitter: float = 0.0,
        false_proposals: int = 0,
        offset_scale: float = 100.0,
        confidence_sigma: float = 50.0,
        confidence_weight: float = 0.1,
        person_threshold: float | None = None,
        optimizer: Callable | None = None,
        lr_schedule: str = "constant",
        ray_fill: bool = False,
    ):
        super().__init__()
        initial_estimator = dict(initial_estimator or {"name": "triangulation"})
        descriptor_radii_px = [float(r) for r in descriptor_radii_px]
        if min(centre_jitter, pose_jitter) < 0 or false_proposals < 0:
            raise ValueError(
                "PRGModule: centre_jitter, pose_jitter and false_proposals must be >= 0, got "
                f"{centre_jitter}, {pose_jitter}, {false_proposals}"
            )
        if offset_scale <= 0 or confidence_sigma <= 0:
            raise ValueError(
                f"PRGModule: offset_scale {offset_scale} and confidence_sigma "
                f"{confidence_sigma} must be positive (mm)"
            )
        net = net_config(net, DEFAULT_NET, "PRGModule")
        self.save_hyperparameters(ignore=["optimizer"])
        self._set_optimisation(optimizer, lr_schedule)
        self.register_buffer(
            "offsets", ring_offsets(descriptor_radii_px, descriptor_directions), persistent=False
        )
        self.register_buffer("template", joint_height_template().float(), persistent=False)
        self.limb_lengths = limb_length_template().float() if ray_fill else None
        skeleton = get_skeleton("canonical15")
        self.limbs = [tuple(limb) for limb in skeleton.limbs]
        self.net = build_net(
            net, "PRGModule", visual_channels=NUM_CHANNELS * int(self.offsets.shape[0]),
            num_joints=skeleton.num_joints,
        )  # fmt: skip
        self._estimator = None

    @property
    def estimator(self) -> Callable[[Frame, Tensor], InitialPoses]:
        """The configured initial estimator (built on first use)."""
        if self._estimator is None:
            from mvgnn.models.estimators import build_estimator

            self._estimator = build_estimator(self.hparams.initial_estimator)
        return self._estimator

    @estimator.setter
    def estimator(self, value: Callable[[Frame, Tensor], InitialPoses]) -> None:
        self._estimator = value
        self._estimator_set = True  # the training transform takes it (else the spec)

    # --- batches -----------------------------------------------------------------------------
    def _graphs(
        self,
        frame: Frame,
        initial: InitialPoses,
        centres: Tensor,
        source: FeatureSource | None = None,
    ) -> Batch:
        return initial_pose_graphs(
            frame, initial, centres, self.template.cpu(), self.offsets.cpu(), self.limbs, source,
            limb_lengths=self.limb_lengths,
        )  # fmt: skip

    def graph_transform(self, stage: str) -> TrainingPoses:
        """The frame -> training pose graphs transform (:class:`TrainingPoses`), with the
        estimator set on this module (``module.estimator = ...``) where there is one, else its
        ``initial_estimator`` spec (built in each DataLoader worker)."""
        hp = self.hparams
        given = self._estimator if getattr(self, "_estimator_set", False) else None
        return TrainingPoses(
            stage, offsets=self.offsets, template=self.template, limbs=self.limbs,
            estimator=given, estimator_spec=hp.initial_estimator,
            centre_jitter=hp.centre_jitter, pose_jitter=hp.pose_jitter,
            false_proposals=hp.false_proposals, limb_lengths=self.limb_lengths,
        )  # fmt: skip

    def training_batch(self, frames: Sequence[Frame], *, validation: bool = False) -> Batch:
        """The pose graphs of ``frames``' people (:class:`TrainingPoses`; fresh draws,
        validation ones seeded by the frame's index: :meth:`frames_to_batch`)."""
        return self.frames_to_batch(frames, training=not validation)

    # --- network -----------------------------------------------------------------------------
    def forward(self, batch: PoseGraphs | Batch) -> tuple[Tensor, Tensor]:
        """Offsets ``[P J, 3]`` (mm) and confidence logits ``[P J]`` (``[P J, 2]`` with the
        network's ``initial_confidence``: the refined and the initial joint's) of one frame's
        pose graphs or a batch of frames'."""
        hp = self.hparams
        offsets, logits = self.net(
            batch.x, batch.joint_type, batch.xyz, batch.mask, batch.edge_index,
            batch.edge_attr, batch.pool_index, batch.skeleton_edge_index,
            count(batch.num_pooled), batch.prior if self.net.prior is not None else None,
            batch.camera if self.net.camera is not None else None,
        )  # fmt: skip
        return offsets * hp.offset_scale, logits

    # --- training ----------------------------------------------------------------------------
    def losses(self, batch: Batch) -> dict[str, Tensor]:
        """``loss`` (L1 on the offsets in units of ``offset_scale`` + weighted confidence
        cross-entropy), and ``mpjpe_before`` / ``mpjpe_after`` (mm) over the true people."""
        hp = self.hparams
        offsets, logits = self(batch)
        valid = batch.target_valid
        count = valid.sum().clamp_min(1)
        target = batch.target.to(offsets)
        l1 = ((offsets - target).abs().sum(-1) * valid).sum() / (3 * count * hp.offset_scale)
        error_after = (offsets - target).norm(dim=-1).detach()
        confidence_target = torch.exp(-0.5 * (error_after / hp.confidence_sigma) ** 2) * valid
        if logits.dim() == 2:  # also the initial joint's confidence (its error: the target)
            before = torch.exp(-0.5 * (target.norm(dim=-1) / hp.confidence_sigma) ** 2) * valid
            confidence_target = torch.stack([confidence_target, before], dim=-1)
        bce = nn.functional.binary_cross_entropy_with_logits(logits, confidence_target)
        return {
            "loss": l1 + hp.confidence_weight * bce,
            "offset_l1": l1,
            "confidence_bce": bce,
            "mpjpe_before": (target.norm(dim=-1) * valid).sum() / count,
            "mpjpe_after": (error_after * valid).sum() / count,
        }

    def _step(self, batch: Batch, stage: str) -> Tensor:
        out = self.losses(batch)
        size = count(batch.num_poses)
        self.log(f"{stage}/loss", out["loss"], batch_size=size, prog_bar=True)
        for key in ("offset_l1", "confidence_bce"):
            self.log(f"{stage}/{key}", out[key], batch_size=size)
        self.log(f"{stage}/mpjpe_before_mm", out["mpjpe_before"], batch_size=size)
        self.log(f"{stage}/mpjpe_after_mm", out["mpjpe_after"], batch_size=size)
        return out["loss"]

    # --- inference ---------------------------------------------------------------------------
    def confident(self, person_confidence: Tensor) -> Tensor:
        """Which people ``[P]`` (bool) pass ``person_threshold`` (all when it is ``None``)."""
        threshold = self.hparams.person_threshold
        if threshold is None:
            return torch.ones_like(person_confidence, dtype=torch.bool)
        return person_confidence >= float(threshold)

    @torch.inference_mode()
    def refine(
        self,
        frame: Frame,
        centres: Tensor,
        initial: InitialPoses | None = None,
        *,
        drop_unsure: bool = True,
        source: FeatureSource | None = None,
    ) -> RefinedPoses:
        """Refined poses of the people at ``centres [P, 3]`` (mm) in ``frame``, from
        ``initial`` (``None``: the configured estimator's). With ``person_threshold`` set and
        ``drop_unsure``, people below it are dropped. ``source``: the frame's evidence
        features where the caller has them (default: :func:`~mvgnn.models.descriptors.
        frame_features` of the frame)."""
        dtype = frame.cameras.dtype
        centres = torch.as_tensor(centres, dtype=dtype).reshape(-1, 3)
        num_joints = len(get_skeleton(frame.evidence.joints).joints)
        if centres.shape[0] == 0:
            empty = torch.zeros(0, num_joints, 3, dtype=dtype)
            return RefinedPoses(empty, empty[..., 0], torch.zeros(0, dtype=dtype), empty)
        if initial is None:
            initial = self.estimator(frame, centres)
        if initial.poses.shape[:1] != centres.shape[:1]:
            raise ValueError(
                f"PRGModule.refine: {initial.poses.shape[0]} initial poses for "
                f"{centres.shape[0]} centres"
            )
        graphs = self._graphs(frame, initial, centres, source)
        offsets, logits = self(self.on_module_device(graphs))
        start = graphs.initial.view(-1, num_joints, 3)
        offsets = offsets.to(dtype).cpu().view(-1, num_joints, 3)
        logits = logits.to(dtype).cpu()
        if logits.dim() == 2:
            # Where the network rates the start above its refinement, the start stays (the
            # logits compared: sigmoids of confident ones are both 1 in float32).
            refined, kept = logits.view(-1, num_joints, 2).unbind(-1)
            offsets = torch.where((kept > refined)[..., None], 0.0, offsets)
            logits = torch.maximum(refined, kept)
        confidence = torch.sigmoid(logits)
        poses = start + offsets
        joint_conf = confidence.view(-1, num_joints)
        person_conf = joint_conf.mean(-1)
        keep = torch.ones_like(person_conf, dtype=torch.bool)
        if drop_unsure:
            keep = self.confident(person_conf)
        return RefinedPoses(poses[keep], joint_conf[keep], person_conf[keep], start[keep])
