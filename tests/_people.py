"""Test helpers shared by modules: 2D people in one skeleton written as another."""

from __future__ import annotations

import numpy as np

from mvgnn.skeletons import get_skeleton

_AS_BODY25 = {"shoulder_centre": ("neck",), "hip_centre": ("mid_hip",),
              "head_centre": ("left_ear", "right_ear")}  # fmt: skip


def canonical_as_body25(people: np.ndarray) -> np.ndarray:
    """canonical15 people ``[P, 15, 3]`` as BODY_25 people ``[P, 25, 3]``: limbs by name, the
    neck at the shoulder centre, the mid-hip at the hip centre, both ears at the head centre,
    the rest not found (0, 0, 0) -- so that the BODY_25 rule gives the canonical15 people
    back."""
    canonical, body = get_skeleton("canonical15"), get_skeleton("body25")
    out = np.zeros((people.shape[0], body.num_joints, 3))
    for j, joint in enumerate(canonical.joints):
        for target in _AS_BODY25.get(joint, (joint,)):
            out[:, body.index(target)] = people[:, j]
    return out
