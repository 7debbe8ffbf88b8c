"""PRG's graphs of a frame: the node inputs (the evidence descriptor, the prior, the
camera features) on :class:`~mvgnn.data.graphs.PoseGraphs` (:func:`initial_pose_graphs`), the start
poses with their missing joints filled (:func:`fill_missing_joints`,
:func:`initial_pose_graphs`) and the training transform (:class:`TrainingPoses`: jittered
initial poses, false proposals, targets)."""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor
from torch_geometric.data import Batch

from mvgnn.data.features import FeatureSource
from mvgnn.data.frame import Frame
from mvgnn.data.graphs import PoseGraphs, count, pose_graphs
from mvgnn.data.pose_bank import load_pose_bank
from mvgnn.data.transforms import GraphTransform
from mvgnn.models.descriptors import frame_features, sample_descriptor
from mvgnn.models.initial_pose import InitialPoses, complete_poses
from mvgnn.skeletons import get_skeleton, mid_hip

__all__ = [
    "TrainingPoses",
    "camera_node_features",
    "fill_missing_joints",
    "initial_pose_graphs",
    "joint_height_template",
    "limb_length_template",
]

ROOT = get_skeleton("canonical15").index("hip_centre")


@functools.cache
def _shipped_bank_poses() -> Tensor:
    """The shipped pose bank's poses ``[N, 15, 3]`` (mm, float64), read once: every pipeline
    and PRG module derives its templates from them. Read only, never written to."""
    return torch.tensor(np.asarray(load_pose_bank().poses), dtype=torch.float64)


def joint_height_template() -> Tensor:
    """Each canonical15 joint's mean height above the root in the shipped pose bank ``[15]``
    (mm): where the joints of a person the initial estimator found nothing of start, above
    or below the centre."""
    poses = _shipped_bank_poses()
    return (poses[..., 2] - poses[:, ROOT : ROOT + 1, 2]).mean(0)


def limb_length_template(joints: str = "canonical15") -> Tensor:
    """The mean length of each limb of ``joints``' skeleton in the shipped pose bank
    ``[L]`` (mm), in the skeleton's limb order."""
    if joints != "canonical15":
        raise ValueError(f"limb_length_template: the pose bank is canonical15, not {joints!r}")
    poses = _shipped_bank_poses()
    a, b = (list(ends) for ends in zip(*get_skeleton(joints).limbs, strict=True))
    return (poses[:, a] - poses[:, b]).norm(dim=-1).mean(0)


def _place_on_rays(
    poses: Tensor, rays: Tensor, centres: Tensor, template: Tensor, lengths: Tensor, joints: str
) -> Tensor:
    """``poses [P, J, 3]`` (mm) with each missing joint that has a ray (``rays [P, J, 2, 3]``,
    see :class:`~mvgnn.models.initial_pose.InitialPoses`) placed on it, a limb's length
    (``lengths [L]``) from a found neighbour: of the two such points the one whose height is
    nearer the joint's mean height (the centre ``[P, 3]`` raised by ``template [J]``), and
    the ray's point nearest the neighbour where the ray passes farther than that. A joint so
    placed serves its neighbours in turn; one with no found neighbour at all goes to the
    ray's point nearest the centre raised by its height."""
    out = poses.clone()
    found = torch.isfinite(poses).all(-1)
    todo = (~found & torch.isfinite(rays).all(-1).all(-1)).clone()
    limbs = get_skeleton(joints).limbs
    neighbours = [[] for _ in range(poses.shape[1])]
    for index, (a, b) in enumerate(limbs):
        neighbours[a].append((b, index))
        neighbours[b].append((a, index))
    height = centres[:, 2:3] + template.to(poses)[None, :]  # [P, J]
    while todo.any():
        placed = False
        for p, j in torch.nonzero(todo).tolist():
            near = [(k, i) for k, i in neighbours[j] if found[p, k]]
            if not near:
                continue
            k, limb = near[0]
            origin, direction = rays[p, j, 0], rays[p, j, 1]
            along = torch.dot(out[p, k] - origin, direction)
            foot = origin + along * direction
            gap2 = (out[p, k] - foot).square().sum()
            half = (lengths[limb].to(poses) ** 2 - gap2).clamp_min(0).sqrt()
            ends = origin + (along + torch.stack([-half, half]))[:, None] * direction
            out[p, j] = ends[(ends[:, 2] - height[p, j]).abs().argmin()]
            found[p, j], todo[p, j], placed = True, False, True
        if not placed:  # no ray joint left next to a found one
            for p, j in torch.nonzero(todo).tolist():
                origin, direction = rays[p, j, 0], rays[p, j, 1]
                guess = torch.cat([centres[p, :2], height[p, j : j + 1]])
                out[p, j] = origin + torch.dot(guess - origin, direction) * direction
                found[p, j], todo[p, j] = True, False
    return out


def fill_missing_joints(
    poses: Tensor,
    centres: Tensor,
    template: Tensor,
    joints: str = "canonical15",
    *,
    rays: Tensor | None = None,
    limb_lengths: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """Missing (NaN) joints of ``poses [P, J, 3]`` (mm) -> their nearest found joint along
    the skeleton (:func:`~mvgnn.models.initial_pose.complete_poses`: a missing wrist starts
    at its elbow); a person with no joint found -> its centre ``[P, 3]`` raised by each
    joint's ``template [J]`` height. Returns the filled poses and ``missing [P, J]``.

    With ``rays [P, J, 2, 3]`` (for missing joints a view sees, e.g. only one view, the ray
    of its pixel; NaN elsewhere: :class:`~mvgnn.models.initial_pose.InitialPoses`) and
    ``limb_lengths [L]`` (mm, :func:`limb_length_template`), those joints are first put on
    their rays, a limb's length from a found neighbour (:func:`_place_on_rays`): the joint
    lies on the ray, and the neighbour fixes its depth along it up to a choice of two.
    ``missing`` still flags them. The limb lengths are canonical15's
    (:func:`limb_length_template`): other joint sets take the neighbour rule alone."""
    missing = ~torch.isfinite(poses).all(-1)
    on_rays = rays is not None and limb_lengths is not None and joints == "canonical15"
    if on_rays and missing.any():
        poses = _place_on_rays(poses, rays.to(poses), centres, template, limb_lengths, joints)
    filled = complete_poses(poses, joints)
    guess = centres[:, None, :].expand_as(poses).clone()
    guess[..., 2] = guess[..., 2] + template.to(poses)[None, :]
    return torch.where(torch.isfinite(filled), filled, guess), missing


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


def initial_pose_graphs(
    frame: Frame,
    initial: InitialPoses,
    centres: Tensor,
    template: Tensor,
    offsets: Tensor,
    limbs: Sequence[tuple[int, int]],
    source: FeatureSource | None = None,
    limb_lengths: Tensor | None = None,
) -> PoseGraphs:
    """The pose graphs of ``initial`` poses at ``centres [P, 3]`` (mm) in ``frame``, their
    missing joints filled (:func:`fill_missing_joints`, ``template [J]``; with
    ``limb_lengths [L]`` a joint one view sees on that view's ray, where ``initial`` has
    rays) and their confidence zero there, with PRG's node inputs: a
    :func:`~mvgnn.data.graphs.pose_graphs` :class:`~mvgnn.data.graphs.PoseGraphs` plus
    ``x [P V J, 16 K]`` (the evidence descriptor at each projection, ``offsets [K, 2]`` px,
    read from ``source``, by default the frame's
    :func:`~mvgnn.models.descriptors.frame_features`),
    ``prior [N, 2]`` (the initial confidence and whether the joint was missing), ``camera
    [N, 7]`` (:func:`camera_node_features`) and ``initial [P J, 3]`` (mm, in the cameras'
    dtype); the network inputs are float32."""
    dtype = frame.cameras.dtype
    poses, missing = fill_missing_joints(
        initial.poses.to(dtype), centres.to(dtype), template, frame.evidence.joints,
        rays=initial.rays, limb_lengths=limb_lengths,
    )  # fmt: skip
    confidence = torch.nan_to_num(initial.confidence.to(dtype)) * ~missing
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


class TrainingPoses(GraphTransform):
    """A frame -> PRG's training pose graphs: initial poses (the estimator's) at the
    ground-truth roots moved by N(0, ``centre_jitter``^2) mm per axis, plus
    ``false_proposals`` centres away from everyone (:func:`_false_centres`), optionally more
    N(0, ``pose_jitter``^2) mm on each joint; with ``target [P J, 3]`` (mm, ground truth
    minus initial), ``target_valid [P J]`` and ``is_person [P]``. Every draw comes from the
    generator given.

    ``estimator``: an estimator object, else one built from ``estimator_spec``
    (:func:`~mvgnn.models.estimators.build_estimator`) at first use; a built one is not
    pickled (each DataLoader worker builds its own). ``offsets``, ``template``: CPU tensors;
    ``limb_lengths``: fill joints one view sees on its ray (:func:`initial_pose_graphs`).
    """

    def __init__(self, stage: str, *, offsets: Tensor, template: Tensor,
                 limbs: Sequence[tuple[int, int]], estimator=None, estimator_spec=None,
                 centre_jitter: float = 50.0, pose_jitter: float = 0.0,
                 false_proposals: int = 0, limb_lengths: Tensor | None = None):  # fmt: skip
        super().__init__(stage)
        self.limb_lengths = None if limb_lengths is None else limb_lengths.detach().cpu()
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
            initial = InitialPoses(
                initial.poses + jitter * self.pose_jitter, initial.confidence, initial.rays
            )
        graphs = initial_pose_graphs(
            frame, initial, centres, self.template, self.offsets, self.limbs,
            limb_lengths=self.limb_lengths,
        )  # fmt: skip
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
