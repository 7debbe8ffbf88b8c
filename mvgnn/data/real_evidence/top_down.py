"""A user's top-down people in any detection skeleton as evidence: :func:`evidence_from_people`
(see :mod:`mvgnn.data.real_evidence`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from mvgnn.data.frame import Evidence2D
from mvgnn.data.readers import DETECTION_SKELETONS
from mvgnn.data.real_evidence.coco import _people_evidence
from mvgnn.data.real_evidence.openpose import _candidate_evidence
from mvgnn.data.real_evidence.people import (
    PeopleRule,
    _people_candidates,
)
from mvgnn.skeletons import get_skeleton

__all__ = ["evidence_from_people"]

# The smallest positive score: the threshold that drops exactly the score-0 joints.
_ANY_SCORE = float(np.nextafter(0.0, 1.0))


def _top_down_candidates(pose: np.ndarray, candidates: Sequence[np.ndarray] | None = None):
    """One view's top-down people ``[P, J, 3]`` as per-joint candidates (the joints scoring
    above 0), each person's row per joint (``[P, J]``, -1 where not found) and each
    candidate's person: the layout of a PAF parse, so :func:`_people_candidates` reads both.

    ``candidates``: per joint ``[n_j, 3]`` every candidate the detector found before it
    assembled people (OpenPose ``--part_candidates``), in its order; a person's joint is the
    candidate at the same place, the others stay ungrouped, as a parse leaves them."""
    num_people, num_joints = pose.shape[:2]
    cands, person_of = [], []
    people = np.full((num_people, num_joints), -1, dtype=np.int64)
    for j in range(num_joints):
        rows = np.flatnonzero(pose[:, j, 2] > 0)
        if candidates is None:
            cands.append(pose[rows, j])
            person_of.append(rows)
            people[rows, j] = np.arange(len(rows))
            continue
        table = np.asarray(candidates[j], dtype=np.float64).reshape(-1, 3)
        owner = np.full(len(table), -1, dtype=np.int64)
        extra = []
        for p in rows.tolist():
            same = np.flatnonzero((table[:, :2] == pose[p, j, :2]).all(1) & (owner < 0))
            if len(same):
                owner[same[0]], people[p, j] = p, same[0]
            else:  # a joint the candidate list lacks is still the person's
                people[p, j] = len(table) + len(extra)
                extra.append(p)
        cands.append(np.concatenate([table, pose[extra, j]]))
        person_of.append(np.concatenate([owner, np.asarray(extra, dtype=np.int64)]))
    return cands, people, person_of


def evidence_from_people(
    people_per_view: Sequence[np.ndarray],
    skeleton: str,
    *,
    min_score: float = 0.05,
    source: str = "detections",
    dtype: torch.dtype = torch.float32,
    candidates: Sequence[Sequence[np.ndarray] | None] | None = None,
) -> Evidence2D:
    """The canonical15 evidence of detected 2D people, one array ``[P_v, J, 3]`` (x px,
    y px, score) per view, all in ``skeleton``; ``candidates``: per view ``None`` or, per
    joint, ``[n_j, 3]`` every candidate the detector found before it assembled people
    (OpenPose ``--part_candidates``): those no person took are kept as ungrouped candidates,
    as the Shelf evaluation path keeps the candidates its PAF parse leaves.

    Every skeleton of :data:`~mvgnn.data.readers.DETECTION_SKELETONS` but canonical15 goes
    through :class:`PeopleRule` by joint name, the rule of the Shelf evaluation path's
    PAF-parsed people (:func:`evidence_from_openpose`): the neck and mid-hip where the
    detector gives them (BODY_25, COCO-18, Halpe-26), else the shoulders' and hips'
    midpoints; the ears' midpoint (or one ear) for the head; the hip centre, else a point
    below the neck, for the person's centre. canonical15 people are taken as they are.

    Joints scoring below ``min_score`` are dropped, and so is every joint scoring 0 even with
    ``min_score=0`` (score 0 means "not detected": OpenPose writes (0, 0, 0)); a midpoint
    is made only from two detected ends and scores the weaker one. Every candidate carries
    its person's index in its view (``keypoint_group`` / ``centre_group``, also in
    ``extras`` as for :func:`evidence_from_coco`). Scores are clamped to [0, 1].
    """
    if skeleton not in DETECTION_SKELETONS:
        raise ValueError(
            f"evidence_from_people: skeleton {skeleton!r}, expected one of {DETECTION_SKELETONS}"
        )
    if not 0.0 <= min_score <= 1.0:
        raise ValueError(f"evidence_from_people: min_score {min_score}, expected in [0, 1]")
    skel = get_skeleton(skeleton)
    people = []
    for v, pose in enumerate(people_per_view):
        pose = np.asarray(pose, dtype=np.float64)
        if pose.size == 0:
            pose = pose.reshape(0, skel.num_joints, 3)
        if pose.ndim != 3 or pose.shape[1:] != (skel.num_joints, 3):
            raise ValueError(
                f"{source}: view {v}: people have shape {pose.shape}, expected "
                f"[P, {skel.num_joints}, 3] ({skeleton} x, y, score)"
            )
        if not np.isfinite(pose).all():
            raise ValueError(f"{source}: view {v}: a pose has a NaN or infinite value")
        people.append(pose)
    threshold = max(float(min_score), _ANY_SCORE)
    if skeleton == "canonical15":
        return _people_evidence(people, threshold, dtype)
    rule = PeopleRule.by_name(skeleton)
    kp_rows, kp_meta, ce_rows, ce_meta = [], [], [], []
    if candidates is not None and len(candidates) != len(people):
        raise ValueError(
            f"{source}: candidates for {len(candidates)} views, people for {len(people)}"
        )
    for v, pose in enumerate(people):
        extra = None if candidates is None else candidates[v]
        if extra is not None and len(extra) != skel.num_joints:
            raise ValueError(
                f"{source}: view {v}: candidates of {len(extra)} joints, expected "
                f"{skel.num_joints} ({skeleton})"
            )
        cands, rows, person_of = _top_down_candidates(pose, extra)
        _people_candidates(cands, rows, person_of, rule, threshold, v,
                           kp_rows, kp_meta, ce_rows, ce_meta)  # fmt: skip
    evidence = _candidate_evidence(kp_rows, kp_meta, ce_rows, ce_meta, len(people), {}, True, dtype)
    # SigmaRule reads the groups from extras where keypoint_person is unknown.
    evidence.extras |= {"keypoint_group": evidence.keypoint_group,
                        "centre_group": evidence.centre_group}  # fmt: skip
    return evidence
