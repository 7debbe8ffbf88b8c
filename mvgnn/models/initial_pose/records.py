"""What an initial-pose estimator gives (:class:`InitialPoses`) and the completion of its poses
for scorers that need every joint (:func:`complete_poses`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from mvgnn.skeletons import get_skeleton


def complete_poses(poses: Tensor, joints: str) -> Tensor:
    """``poses [P, J, 3]`` (mm, NaN where a joint was not found) with each missing joint
    placed at its nearest found joint along the skeleton's limbs (fewest limbs, then the
    lower index); a pose with no joint found stays NaN.

    For scorers that take one complete pose per person (Shelf PCP3D takes the pose of least
    mean joint error: one NaN joint would make a person's pose lose to any other person's):
    a missing wrist at its elbow fails its own limb only.
    """
    skeleton = get_skeleton(joints)
    num_joints = skeleton.num_joints
    neighbours = [[] for _ in range(num_joints)]
    for a, b in skeleton.limbs:
        neighbours[a].append(b)
        neighbours[b].append(a)
    # Breadth-first order of every joint from each joint: its nearest joints first.
    nearest = []
    for start in range(num_joints):
        order, seen, frontier = [], {start}, [start]
        while frontier:
            nxt = sorted({n for j in frontier for n in neighbours[j] if n not in seen})
            seen.update(nxt)
            order.extend(nxt)
            frontier = nxt
        nearest.append(order)
    out = poses.clone()
    found = torch.isfinite(poses).all(-1)  # [P, J]
    for p, j in torch.nonzero(~found).tolist():
        for k in nearest[j]:
            if found[p, k]:
                out[p, j] = poses[p, k]
                break
    return out


@dataclass
class InitialPoses:
    """``poses [P, J, 3]`` (mm; NaN where a joint was not found) and ``confidence [P, J]`` in
    [0, 1] (the inlier candidates' summed scores over the number of views).

    ``rays [P, J, 2, 3]`` (optional): for a joint not found that a view does see, the world
    ray of its pixel there (origin mm, unit direction; NaN elsewhere): the joint lies on it,
    which :func:`~mvgnn.models.prg.fill_missing_joints` uses to place it.
    """

    poses: Tensor
    confidence: Tensor
    rays: Tensor | None = None
