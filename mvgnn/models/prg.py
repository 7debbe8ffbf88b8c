"""PRG, the pose regression graph (paper section 3.4 and appendix figure (c)).

An initial 3D pose of a person, projected into the ``V`` views, gives a graph with a node per
(joint, view): single-view skeleton edges and cross-view same-joint edges, with the one-hot
edge type as the EdgeConv-E edge attribute (:func:`~mvgnn.data.graphs.pose_graphs`). A node
holds what its view says around the joint's projection: the evidence descriptor (16 heatmap
channels at the pixel and at ring offsets around it), the one-hot joint type and the
normalised initial xyz, each through one FC, concatenated. Two residual EdgeConv-E layers pass
messages over the whole graph; a max-pool over the views coarsens it to the skeleton; three
residual EdgeConv-E layers pass messages along the limbs; one MLP regresses each joint's 3D
offset (mm, world) and a parallel MLP its confidence.

Two inputs go beyond the paper, each switchable by its width in the network
(``net.prior_embed`` and ``net.camera_embed``; 0: off):

* the prior: the initial estimator's per-joint confidence and whether it found the
  joint at all (a missing joint starts at its nearest found joint, see
  :func:`fill_missing_joints`), so the network can tell a measured joint from a guess.
* the camera: per node, the world directions of its view's image x and y axes and the
  view's mm per pixel at the joint's depth. An image displacement (what the descriptor sees)
  only becomes a 3D offset through the camera; without this, a max-pool over views that do
  not know which camera they are cannot say which way to move a joint.

Views where a joint falls outside the image or behind the camera are masked: such a node sends
no message and is left out of the pool. Nothing depends on the number of views, so a PRG
trained on 5 cameras runs on 3.

:class:`PRGNet` is the network; :class:`PRGModule` the Lightning system: initial poses from a
chosen estimator (:mod:`mvgnn.models.estimators`) at the ground-truth centres jittered like
proposals, optionally more jitter on the poses (the official code's), optionally false
proposals away from everyone (which teach the confidence head to reject them), the L1 loss on
the offsets and a cross-entropy on the confidence.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn
from torch_geometric.data import Batch
from torch_geometric.utils import scatter

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.graphs import PoseGraphs, count, pose_graphs
from mvgnn.data.heatmaps import NUM_CHANNELS
from mvgnn.data.pose_bank import load_pose_bank
from mvgnn.data.transforms import GraphTransform
from mvgnn.models.base import FrameGraphModule
from mvgnn.models.descriptors import frame_features, ring_offsets, sample_descriptor
from mvgnn.models.initial_pose import InitialPoses, complete_poses
from mvgnn.models.nets import build_net, net_config, optimizer_factory
from mvgnn.nn import FactorizedEdgeConvE
from mvgnn.skeletons import get_skeleton, mid_hip

__all__ = [
    "DEFAULT_NET",
    "PRGModule",
    "PRGNet",
    "RefinedPoses",
    "TrainingPoses",
    "fill_missing_joints",
    "initial_pose_graphs",
    "joint_height_template",
    "pose_batch",
]

ROOT = get_skeleton("canonical15").index("hip_centre")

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


def joint_height_template() -> Tensor:
    """Each canonical15 joint's mean height above the root in the shipped pose bank ``[15]``
    (mm): where the joints of a person the initial estimator found nothing of start, above
    or below the centre."""
    poses = torch.tensor(np.asarray(load_pose_bank().poses), dtype=torch.float64)  # [N, 15, 3]
    return (poses[..., 2] - poses[:, ROOT : ROOT + 1, 2]).mean(0)


def fill_missing_joints(
    poses: Tensor, centres: Tensor, template: Tensor, joints: str = "canonical15"
) -> tuple[Tensor, Tensor]:
    """Missing (NaN) joints of ``poses [P, J, 3]`` (mm) -> their nearest found joint along
    the skeleton (:func:`~mvgnn.models.initial_pose.complete_poses`: a missing wrist starts
    at its elbow); a person with no joint found -> its centre ``[P, 3]`` raised by each
    joint's ``template [J]`` height. Returns the filled poses and ``missing [P, J]``."""
    missing = ~torch.isfinite(poses).all(-1)
    filled = complete_poses(poses, joints)
    guess = centres[:, None, :].expand_as(poses).clone()
    guess[..., 2] = guess[..., 2] + template.to(poses)[None, :]
    return torch.where(torch.isfinite(filled), filled, guess), missing


class PRGNet(nn.Module):
    r"""The PRG network: per-joint 3D offsets and confidences of initial poses.

    .. math::
        \mathbf{h}^0 = \Vert_k \mathrm{ReLU}(W_k \mathbf{u}_k), \quad
        \mathbf{h}^{l+1} = S_l \mathbf{h}^l + \mathrm{EdgeConvE}_l(\mathbf{h}^l, \mathbf{e}),
        \quad \mathbf{g}_j = \max_{v\ \mathrm{sees}\ j} \mathbf{h}^2_{j,v}, \quad
        \mathbf{g}^{l+1} = S_l \mathbf{g}^l + \mathrm{EdgeConvE}_l(\mathbf{g}^l)

    then ``offset_j = MLP_o(g_j)`` and ``logit_j = MLP_c(g_j)``; ``u_k`` are the node inputs
    (visual, joint type, xyz and, if enabled, prior and camera).

    Args:
        visual_channels: width of the visual input (``16 K`` for ``K`` descriptor offsets).
        num_joints: ``J`` (the one-hot joint type).
        hidden_channels: width of the EdgeConv-E layers.
        visual_embed, joint_embed, coord_embed: the input FC widths.
        prior_embed: width of the prior FC (confidence, missing); 0 disables the input.
        camera_embed: width of the camera FC (image axes, mm per px); 0 disables it.
        cross_layers: EdgeConv-E layers over the joints-by-views graph (the paper: 2).
        skeleton_layers: EdgeConv-E layers over the pooled skeleton (the paper: 3).
        head_hidden: hidden width of the two-layer offset and confidence MLPs.
    """

    def __init__(
        self,
        visual_channels: int,
        num_joints: int = 15,
        hidden_channels: int = 64,
        visual_embed: int = 64,
        joint_embed: int = 16,
        coord_embed: int = 16,
        prior_embed: int = 8,
        camera_embed: int = 16,
        cross_layers: int = 2,
        skeleton_layers: int = 3,
        head_hidden: int = 64,
    ):
        super().__init__()

        def fc(n_in: int, n_out: int) -> nn.Module:
            return nn.Sequential(nn.Linear(n_in, n_out), nn.ReLU())

        self.num_joints = num_joints
        self.visual = fc(visual_channels, visual_embed)
        self.joint = fc(num_joints, joint_embed)
        self.coords = fc(3, coord_embed)
        self.prior = fc(2, prior_embed) if prior_embed > 0 else None
        self.camera = fc(7, camera_embed) if camera_embed > 0 else None
        width = visual_embed + joint_embed + coord_embed + prior_embed + camera_embed
        self.cross, self.cross_skips = self._stack(width, hidden_channels, cross_layers, 2)
        width = hidden_channels if cross_layers else width
        self.skeleton, self.skeleton_skips = self._stack(width, hidden_channels, skeleton_layers, 0)
        width = hidden_channels if skeleton_layers else width
        self.offset_head = nn.Sequential(
            nn.Linear(width, head_hidden), nn.ReLU(), nn.Linear(head_hidden, 3)
        )
        self.confidence_head = nn.Sequential(
            nn.Linear(width, head_hidden), nn.ReLU(), nn.Linear(head_hidden, 1)
        )
        # Start from "keep the initial pose": the refinement is learned as a correction.
        nn.init.zeros_(self.offset_head[-1].weight)
        nn.init.zeros_(self.offset_head[-1].bias)

    @staticmethod
    def _stack(width: int, hidden: int, layers: int, edge_dim: int):
        convs, skips = nn.ModuleList(), nn.ModuleList()
        for _ in range(layers):
            convs.append(FactorizedEdgeConvE(width, hidden, edge_dim=edge_dim, act_last=True))
            skips.append(nn.Identity() if width == hidden else nn.Linear(width, hidden))
            width = hidden
        return convs, skips

    def embed(self, x, joint_type, xyz, prior=None, camera=None) -> Tensor:
        """The first node features ``[N, H0]`` from the node inputs (``[N, *]`` each)."""
        onehot = nn.functional.one_hot(joint_type, self.num_joints).to(x.dtype)
        parts = [self.visual(x), self.joint(onehot), self.coords(xyz)]
        if self.prior is not None:
            parts.append(self.prior(prior))
        if self.camera is not None:
            parts.append(self.camera(camera))
        return torch.cat(parts, dim=-1)

    def forward(
        self,
        x: Tensor,
        joint_type: Tensor,
        xyz: Tensor,
        mask: Tensor,
        edge_index: Tensor,
        edge_attr: Tensor,
        pool_index: Tensor,
        skeleton_edge_index: Tensor,
        num_pooled: int,
        prior: Tensor | None = None,
        camera: Tensor | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Offsets ``[num_pooled, 3]`` (in units of the module's offset scale) and confidence
        logits ``[num_pooled]`` of the joints of a batch of pose graphs.

        Args:
            x ``[N, F]``, joint_type ``[N]`` long, xyz ``[N, 3]``, mask ``[N]`` bool (the view
            sees the joint; edges out of unseen nodes are dropped here), edge_index ``[2, E]``
            with edge_attr ``[E, 2]``, pool_index ``[N]`` (node -> joint), the pooled graph's
            skeleton_edge_index ``[2, E']``, num_pooled (``P J``), prior ``[N, 2]`` and
            camera ``[N, 7]`` where the network takes them.
        """
        keep = mask[edge_index[0]]
        edge_index, edge_attr = edge_index[:, keep], edge_attr[keep]
        h = self.embed(x, joint_type, xyz, prior, camera)
        for conv, skip in zip(self.cross, self.cross_skips, strict=True):
            h = skip(h) + conv(h, edge_index, edge_attr)
        # A joint no view sees pools to zeros (scatter's empty max) and is refined from its
        # neighbours along the skeleton only.
        g = scatter(h[mask], pool_index[mask], dim=0, dim_size=num_pooled, reduce="max")
        for conv, skip in zip(self.skeleton, self.skeleton_skips, strict=True):
            g = skip(g) + conv(g, skeleton_edge_index)
        return self.offset_head(g), self.confidence_head(g).squeeze(-1)


# --- graphs ---------------------------------------------------------------------------------
def camera_node_features(frame: Frame, graphs: PoseGraphs) -> Tensor:
    """Per node ``[N, 7]``: the world directions of its view's image x and y axes (rows of
    ``R``) and its mm per pixel at the joint's depth / 10 (a 1 m deep joint seen at f = 1000 px:
    0.1)."""
    cams = frame.cameras
    view = graphs.view_index
    world = graphs.world.to(cams.dtype)
    rotation = cams.R[view]  # [N, 3, 3]
    depth = (rotation[:, 2] * world).sum(-1) + cams.t[view, 2]
    mm_per_px = depth.clamp_min(1.0) / cams.K[view, 0, 0]
    return torch.cat([rotation[:, 0], rotation[:, 1], mm_per_px[:, None] / 10.0], dim=1)


def pose_batch(
    frame: Frame,
    poses: Tensor,
    confidence: Tensor,
    missing: Tensor,
    offsets: Tensor,
    limbs: Sequence[tuple[int, int]],
    source: FeatureSource | None = None,
) -> PoseGraphs:
    """The pose graphs of ``poses [P, J, 3]`` (mm, missing joints already filled) in
    ``frame``, with PRG's node inputs: a :func:`~mvgnn.data.graphs.pose_graphs`
    :class:`~mvgnn.data.graphs.PoseGraphs` plus
    ``x [P V J, 16 K]`` (the evidence descriptor at each projection, ``offsets [K, 2]`` px,
    read from ``source``, by default the frame's
    :func:`~mvgnn.models.descriptors.frame_features`),
    ``prior [N, 2]`` (the initial ``confidence [P, J]`` and ``missing [P, J]``), ``camera
    [N, 7]`` (:func:`camera_node_features`) and ``initial [P J, 3]`` (mm, in the cameras'
    dtype); the network inputs are float32."""
    poses = torch.as_tensor(poses, dtype=frame.cameras.dtype)
    graphs = pose_graphs(
        poses, frame.cameras, limbs, space_center=frame.space_center, space_size=frame.space_size
    )
    num_people, num_joints = int(poses.shape[0]), int(poses.shape[1])
    num_views = frame.num_views
    # Node order p * V J + v * J + j; the descriptor wants [V, points, 2].
    pixels = graphs.pixel.view(num_people, num_views, num_joints, 2).transpose(0, 1)
    source = frame_features(frame) if source is None else source
    desc = sample_descriptor(source, pixels.reshape(num_views, -1, 2), offsets.to(pixels))
    desc = desc.view(num_views, num_people, num_joints, -1).transpose(0, 1)
    graphs.x = desc.reshape(num_people * num_views * num_joints, -1).float()

    def per_node(t: Tensor) -> Tensor:  # [P, ...] -> [P V J, ...]
        nodes = num_people * num_views * num_joints
        return t[:, None].expand(-1, num_views, *t.shape[1:]).reshape(nodes, *t.shape[2:])

    graphs.world = per_node(poses)
    prior = torch.stack([confidence.to(poses.dtype), missing.to(poses.dtype)], dim=-1)
    graphs.prior = per_node(prior).float()
    graphs.camera = camera_node_features(frame, graphs).float()
    graphs.xyz = graphs.xyz.float()
    graphs.initial = poses.reshape(-1, 3)
    return graphs


def initial_pose_graphs(
    frame: Frame,
    initial: InitialPoses,
    centres: Tensor,
    template: Tensor,
    offsets: Tensor,
    limbs: Sequence[tuple[int, int]],
    source: FeatureSource | None = None,
) -> PoseGraphs:
    """:func:`pose_batch` of ``initial`` poses at ``centres [P, 3]`` (mm): their missing
    joints filled (:func:`fill_missing_joints`, ``template [J]``), their confidence zero
    there."""
    dtype = frame.cameras.dtype
    poses, missing = fill_missing_joints(
        initial.poses.to(dtype), centres.to(dtype), template, frame.evidence.joints
    )
    confidence = torch.nan_to_num(initial.confidence.to(dtype)) * ~missing
    return pose_batch(frame, poses, confidence, missing, offsets, limbs, source)


class TrainingPoses(GraphTransform):
    """A frame -> PRG's training pose graphs: initial poses (the estimator's) at the
    ground-truth roots moved by N(0, ``centre_jitter``^2) mm per axis, plus
    ``false_proposals`` centres away from everyone (:func:`_false_centres`), optionally more
    N(0, ``pose_jitter``^2) mm on each joint; with ``target [P J, 3]`` (mm, ground truth
    minus initial), ``target_valid [P J]`` and ``is_person [P]``. Every draw comes from the
    generator given.

    ``estimator``: an estimator object, else one built from ``estimator_spec``
    (:func:`~mvgnn.models.estimators.build_estimator`) at first use; a built one is not
    pickled (each DataLoader worker builds its own). ``offsets``, ``template``: CPU tensors.
    """

    def __init__(self, stage: str, *, offsets: Tensor, template: Tensor,
                 limbs: Sequence[tuple[int, int]], estimator=None, estimator_spec=None,
                 centre_jitter: float = 50.0, pose_jitter: float = 0.0,
                 false_proposals: int = 0):  # fmt: skip
        super().__init__(stage)
        if estimator is None and estimator_spec is None:
            raise ValueError("TrainingPoses: give an estimator or an estimator_spec")
        self.offsets, self.template = offsets.detach().cpu(), template.detach().cpu()
        self.limbs = [tuple(limb) for limb in limbs]
        self.estimator_spec = None if estimator_spec is None else dict(estimator_spec)
        self._given = estimator is not None
        self._estimator = estimator
        self.centre_jitter, self.pose_jitter = float(centre_jitter), float(pose_jitter)
        self.false_proposals = int(false_proposals)

    @property
    def estimator(self):
        if self._estimator is None:
            from mvgnn.models.estimators import build_estimator

            self._estimator = build_estimator(self.estimator_spec)
        return self._estimator

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        if not self._given:
            state["_estimator"] = None
        return state

    def __call__(self, frame: Frame, generator: torch.Generator) -> PoseGraphs:
        self.ground_truth(frame, "PRGModule", evidence_joints=True)
        dtype = frame.cameras.dtype
        truth = frame.poses.to(dtype)
        roots = mid_hip(truth, frame.pose_joints).to(dtype)
        noise = torch.randn(roots.shape, generator=generator, dtype=dtype)
        centres = roots + noise * self.centre_jitter
        false = _false_centres(frame, roots, self.false_proposals, generator)
        centres = torch.cat([centres, false])
        num_true, num_joints = truth.shape[0], truth.shape[1]
        if centres.shape[0]:
            initial = self.estimator(frame, centres)
        else:
            empty = truth.new_zeros(0, num_joints, 3)
            initial = InitialPoses(empty, empty[..., 0])
        if self.pose_jitter > 0:
            jitter = torch.randn(initial.poses.shape, generator=generator, dtype=dtype)
            initial = InitialPoses(initial.poses + jitter * self.pose_jitter, initial.confidence)
        graphs = initial_pose_graphs(
            frame, initial, centres, self.template, self.offsets, self.limbs
        )
        start = graphs.initial.view(-1, num_joints, 3)
        target = torch.zeros_like(start)
        target[:num_true] = truth - start[:num_true]
        valid = torch.zeros(start.shape[:2], dtype=torch.bool)
        valid[:num_true] = torch.isfinite(truth).all(-1)
        graphs.target = torch.nan_to_num(target).reshape(-1, 3)
        graphs.target_valid = valid.reshape(-1)
        graphs.is_person = torch.arange(centres.shape[0]) < num_true
        return graphs

    def collate(self, samples: Sequence[PoseGraphs]) -> Batch:
        if not any(count(s.num_poses) for s in samples):
            raise ValueError("PRGModule: a training batch without any person or proposal")
        return super().collate(samples)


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
        optimizer: a partial ``torch.optim`` constructor; Adam(lr=5e-5) (the paper) if omitted.
        lr_schedule: ``constant`` or ``cosine``
            (:attr:`~mvgnn.models.base.FrameGraphModule.lr_schedule`).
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
        self._set_lr_schedule(lr_schedule)
        self.optimizer_factory = optimizer_factory(optimizer)
        self.register_buffer(
            "offsets", ring_offsets(descriptor_radii_px, descriptor_directions), persistent=False
        )
        self.register_buffer("template", joint_height_template().float(), persistent=False)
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
            frame, initial, centres, self.template.cpu(), self.offsets.cpu(), self.limbs, source
        )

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
            false_proposals=hp.false_proposals,
        )  # fmt: skip

    def training_batch(self, frames: Sequence[Frame], *, validation: bool = False) -> Batch:
        """The pose graphs of ``frames``' people (:class:`TrainingPoses`; fresh draws,
        validation ones seeded by the frame's index: :meth:`frames_to_batch`)."""
        return self.frames_to_batch(frames, training=not validation)

    # --- network -----------------------------------------------------------------------------
    def forward(self, batch: PoseGraphs | Batch) -> tuple[Tensor, Tensor]:
        """Offsets ``[P J, 3]`` (mm) and confidence logits ``[P J]`` of one frame's pose graphs
        or a batch of frames'."""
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
        poses = start + offsets.to(dtype).cpu().view(-1, num_joints, 3)
        joint_conf = torch.sigmoid(logits).to(dtype).cpu().view(-1, num_joints)
        person_conf = joint_conf.mean(-1)
        keep = torch.ones_like(person_conf, dtype=torch.bool)
        if drop_unsure:
            keep = self.confident(person_conf)
        return RefinedPoses(poses[keep], joint_conf[keep], person_conf[keep], start[keep])


def _false_centres(
    frame: Frame, roots: Tensor, count: int, generator: torch.Generator | None
) -> Tensor:
    """Up to ``count`` centres ``[n, 3]`` (mm) drawn uniformly on the capture floor plane at
    the roots' mean height, each at least 1 m from every root."""
    if count <= 0:
        return roots.new_zeros(0, 3)
    center = frame.space_center.to(roots)
    size = frame.space_size.to(roots)
    draws = center + (torch.rand(8 * count, 3, generator=generator, dtype=roots.dtype) - 0.5) * size
    draws[:, 2] = roots[:, 2].mean() if roots.shape[0] else center[2] - size[2] / 4
    if roots.shape[0]:
        draws = draws[torch.cdist(draws, roots).min(dim=1).values >= 1000.0]
    return draws[:count]
