"""What every reader of real detections shares (see :mod:`mvgnn.data.real_evidence`): the
joint sets, the BODY_25 source of each canonical joint (:func:`body25_candidate_sources`)
and the assembly of candidate tables into :class:`~mvgnn.data.frame.Evidence2D`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from mvgnn.data.frame import Evidence2D
from mvgnn.data.noise import BODY25_TO_CANONICAL15_CANDIDATES
from mvgnn.skeletons import get_skeleton

__all__ = ["BODY25", "CANONICAL", "COCO17", "HIP_CENTRE", "body25_candidate_sources"]

CANONICAL = get_skeleton("canonical15")
BODY25 = get_skeleton("body25")
COCO17 = get_skeleton("coco17")
HIP_CENTRE = CANONICAL.index("hip_centre")


def body25_candidate_sources(mapping=None) -> tuple[int, ...]:
    """The BODY_25 joint index feeding each of the 15 canonical joints.

    ``mapping``: a sequence of 15 BODY_25 indices or names (in canonical order), or a mapping
    canonical joint name -> BODY_25 index or name; the project's
    ``BODY25_TO_CANONICAL15_CANDIDATES`` (:mod:`mvgnn.data.noise`) by default.
    """
    if mapping is None:
        mapping = BODY25_TO_CANONICAL15_CANDIDATES
    if isinstance(mapping, Mapping):
        missing = [j for j in CANONICAL.joints if j not in mapping]
        if missing:
            raise ValueError(f"BODY_25 candidate mapping: no source for canonical joints {missing}")
        mapping = [mapping[j] for j in CANONICAL.joints]
    mapping = list(mapping)
    if len(mapping) != CANONICAL.num_joints:
        raise ValueError(
            f"BODY_25 candidate mapping: {len(mapping)} entries, expected "
            f"{CANONICAL.num_joints} (one per canonical15 joint)"
        )
    out = []
    for joint, src in zip(CANONICAL.joints, mapping, strict=True):
        index = BODY25.index(src) if isinstance(src, str) else int(src)
        if not 0 <= index < BODY25.num_joints:
            raise ValueError(
                f"BODY_25 candidate mapping: {joint} <- {src!r} is not a BODY_25 joint"
            )
        out.append(index)
    return tuple(out)


def _as_candidates(array, where: str) -> np.ndarray:
    a = np.asarray(array, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{where}: candidates have shape {a.shape}, expected [n, 3] (x, y, score)")
    if not np.isfinite(a).all():
        raise ValueError(f"{where}: a candidate has a NaN or infinite value")
    return a


def _empty_evidence(num_views: int, dtype: torch.dtype, extras: dict) -> Evidence2D:
    z = torch.zeros(0, dtype=torch.long)
    return Evidence2D(
        torch.zeros(0, 3, dtype=dtype), z, z, torch.zeros(0, 3, dtype=dtype), z, num_views,
        "canonical15", extras=extras,
    )  # fmt: skip


def _with_centres(
    table: torch.Tensor,
    view: torch.Tensor,
    joint: torch.Tensor,
    num_views: int,
    extras: dict,
    group: torch.Tensor | None = None,
) -> Evidence2D:
    """canonical15 evidence whose person-centre candidates are its hip-centre candidates
    (with their 2D person ``group [K]`` where given)."""
    is_centre = joint == HIP_CENTRE
    return Evidence2D(
        keypoints=table,
        keypoint_view=view,
        keypoint_joint=joint,
        centres=table[is_centre].clone(),
        centre_view=view[is_centre],
        num_views=num_views,
        joints="canonical15",
        extras=extras,
        keypoint_group=group,
        centre_group=None if group is None else group[is_centre],
    )
