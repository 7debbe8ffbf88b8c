"""The one typed record of a frame that every data source yields and every model consumes.

A :class:`Frame` holds the rig, the per-view 2D evidence and, where known, the ground truth.
Synthetic scenes, the real Shelf detections and Panoptic frames all come out as this record,
so switching the data source changes nothing downstream.

2D evidence is stored as flat tables (as PyG stores graphs): one row per keypoint
candidate or per person-centre candidate, with the view (and joint) it belongs to. A view
with no detections simply has no rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import torch
from torch import Tensor

from mvgnn.geometry import Camera

__all__ = ["Evidence2D", "Frame", "ranks_in_groups"]


def ranks_in_groups(group: Tensor, num_groups: int) -> tuple[Tensor, Tensor]:
    """The rank of each row within its group, and the group sizes.

    For flat candidate tables scattered into padded ``[groups, Kmax]`` tables (e.g. a group
    per (view, joint)): ``rank [N]`` (0 for the first row of a group, in row order) and
    ``counts [num_groups]``.
    """
    counts = torch.bincount(group, minlength=num_groups)
    order = torch.sort(group, stable=True).indices
    first = torch.cumsum(counts, 0) - counts
    rank = torch.empty_like(group)
    rank[order] = torch.arange(group.numel(), device=group.device) - first[group[order]]
    return rank, counts


@dataclass
class Evidence2D:
    """The 2D evidence of one frame over ``V`` views, as flat candidate tables.

    Attributes:
        keypoints: ``[K, 3]`` keypoint candidates (x px, y px, score in [0, 1]).
        keypoint_view: ``[K]`` long, the view of each candidate.
        keypoint_joint: ``[K]`` long, the joint type (index into ``joints``' skeleton).
        centres: ``[C, 3]`` 2D person-centre candidates (x px, y px, score).
        centre_view: ``[C]`` long.
        num_views: ``V``.
        joints: the skeleton name of ``keypoint_joint`` (see :mod:`mvgnn.skeletons`).
        keypoint_person: ``[K]`` long, the ground-truth person of each candidate where known
            (synthetic scenes), ``-1`` for a false positive or unknown; ``None`` if unknown.
        centre_person: ``[C]`` long, likewise for the centre candidates.
        keypoint_group: ``[K]`` long, the 2D person of each candidate within its view as a
            2D parse found it (e.g. :func:`mvgnn.data.paf_parse.parse_view`; ids count from 0
            in each view), ``-1`` for a candidate the parse left ungrouped; ``None`` where no
            parse was made.
        centre_group: ``[C]`` long, likewise: the 2D person a centre candidate was made from.
        extras: anything a source wants to pass along (e.g. real OpenPose PAF matrices).
    """

    keypoints: Tensor
    keypoint_view: Tensor
    keypoint_joint: Tensor
    centres: Tensor
    centre_view: Tensor
    num_views: int
    joints: str
    keypoint_person: Tensor | None = None
    centre_person: Tensor | None = None
    extras: dict = field(default_factory=dict)
    keypoint_group: Tensor | None = None
    centre_group: Tensor | None = None

    def __post_init__(self) -> None:
        k, c = self.keypoints.shape[0], self.centres.shape[0]
        checks = [
            ("keypoints", tuple(self.keypoints.shape[1:]), (3,)),
            ("keypoint_view", tuple(self.keypoint_view.shape), (k,)),
            ("keypoint_joint", tuple(self.keypoint_joint.shape), (k,)),
            ("centres", tuple(self.centres.shape[1:]), (3,)),
            ("centre_view", tuple(self.centre_view.shape), (c,)),
        ]
        if self.keypoint_person is not None:
            checks.append(("keypoint_person", tuple(self.keypoint_person.shape), (k,)))
        if self.centre_person is not None:
            checks.append(("centre_person", tuple(self.centre_person.shape), (c,)))
        if self.keypoint_group is not None:
            checks.append(("keypoint_group", tuple(self.keypoint_group.shape), (k,)))
        if self.centre_group is not None:
            checks.append(("centre_group", tuple(self.centre_group.shape), (c,)))
        for name, got, want in checks:
            if got != want:
                raise ValueError(f"Evidence2D: {name} has shape {got}, expected {want}")
        for name, views in (
            ("keypoint_view", self.keypoint_view),
            ("centre_view", self.centre_view),
        ):
            if views.numel() and (views.min() < 0 or views.max() >= self.num_views):
                raise ValueError(f"Evidence2D: {name} outside 0..{self.num_views - 1}")

    def view(self, v: int) -> tuple[Tensor, Tensor, Tensor]:
        """View ``v``'s keypoints ``[k, 3]``, their joints ``[k]`` and its centres ``[c, 3]``."""
        kp = self.keypoint_view == v
        return self.keypoints[kp], self.keypoint_joint[kp], self.centres[self.centre_view == v]

    def centre_lists(self) -> list[Tensor]:
        """Per view, its centre candidates' pixels ``[c_v, 2]`` (the MMG builder's input)."""
        return [self.centres[self.centre_view == v, :2] for v in range(self.num_views)]

    def subset_views(self, views: list[int]) -> Evidence2D:
        """The evidence of the chosen views, renumbered ``0..len(views) - 1`` in that order."""
        remap = torch.full((self.num_views,), -1, dtype=torch.long)
        remap[torch.as_tensor(views, dtype=torch.long)] = torch.arange(len(views))
        kp = remap[self.keypoint_view] >= 0
        ce = remap[self.centre_view] >= 0
        return replace(
            self,
            keypoints=self.keypoints[kp],
            keypoint_view=remap[self.keypoint_view[kp]],
            keypoint_joint=self.keypoint_joint[kp],
            centres=self.centres[ce],
            centre_view=remap[self.centre_view[ce]],
            num_views=len(views),
            keypoint_person=None if self.keypoint_person is None else self.keypoint_person[kp],
            centre_person=None if self.centre_person is None else self.centre_person[ce],
            keypoint_group=None if self.keypoint_group is None else self.keypoint_group[kp],
            centre_group=None if self.centre_group is None else self.centre_group[ce],
        )


@dataclass
class Frame:
    """One multi-view frame: rig, evidence and (optional) ground truth. Lengths in mm.

    Attributes:
        cameras: the rig camera ``[V]`` (see :class:`mvgnn.geometry.Camera`).
        evidence: the 2D evidence of the ``V`` views.
        poses: ground-truth 3D poses ``[P, J, 3]`` (mm, world) in skeleton ``pose_joints``;
            ``None`` where unknown (inference on a user's data).
        person_ids: ``[P]`` long, the dataset's person ids (e.g. Shelf actors 0..3).
        pose_joints: skeleton name of ``poses``.
        space_center, space_size: the capture space ``[3]`` (mm): centre and full extent.
        view_names: one label per view.
        index: the frame's index in its source (e.g. 0..300 for the Shelf test frames).
        source: where it came from (``"synthetic"``, ``"shelf"``, ...).
    """

    cameras: Camera
    evidence: Evidence2D
    poses: Tensor | None = None
    person_ids: Tensor | None = None
    pose_joints: str = "canonical15"
    space_center: Tensor = field(default_factory=lambda: torch.zeros(3))
    space_size: Tensor = field(default_factory=lambda: torch.tensor([8000.0, 8000.0, 2000.0]))
    view_names: list[str] | None = None
    index: int = 0
    source: str = ""

    def __post_init__(self) -> None:
        if self.cameras.K.dim() != 3:
            raise ValueError("Frame: cameras must be a rig camera [V]")
        if int(self.cameras.K.shape[0]) != self.evidence.num_views:
            raise ValueError(
                f"Frame: {self.cameras.K.shape[0]} cameras but evidence of "
                f"{self.evidence.num_views} views"
            )
        if self.poses is not None and (self.poses.dim() != 3 or self.poses.shape[-1] != 3):
            raise ValueError(
                f"Frame: poses has shape {tuple(self.poses.shape)}, expected [P, J, 3]"
            )

    @property
    def num_views(self) -> int:
        return self.evidence.num_views

    @property
    def num_people(self) -> int:
        return 0 if self.poses is None else int(self.poses.shape[0])

    def subset_views(self, views: list[int]) -> Frame:
        """The same frame seen by the chosen views only (e.g. Panoptic 5 -> 3 cameras)."""
        index = torch.as_tensor(views, dtype=torch.long)
        names = None if self.view_names is None else [self.view_names[v] for v in views]
        return replace(
            self,
            cameras=self.cameras[index],
            evidence=self.evidence.subset_views(list(views)),
            view_names=names,
        )
