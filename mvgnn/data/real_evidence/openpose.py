"""Bottom-up OpenPose BODY_25 candidates as evidence: :func:`evidence_from_openpose` and the
candidate-table assembly :func:`_candidate_evidence` (see :mod:`mvgnn.data.real_evidence`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from mvgnn.data.frame import Evidence2D
from mvgnn.data.readers import BODY25_PAF_PAIRS, OpenPoseFrame
from mvgnn.data.real_evidence.common import (
    BODY25,
    CANONICAL,
    HIP_CENTRE,
    _as_candidates,
    _empty_evidence,
    body25_candidate_sources,
)
from mvgnn.data.real_evidence.people import (
    CONSTRUCTED,
    OPENPOSE_HEAD_MODES,
    PeopleRule,
    _people_candidates,
)

__all__ = ["evidence_from_openpose"]


def evidence_from_openpose(
    frames: Sequence[OpenPoseFrame],
    *,
    mapping=None,
    parse: bool = False,
    head: str | None = None,
    parse_options: Mapping | None = None,
    min_score: float = 0.0,
    ungrouped: bool = True,
    source: str = "openpose",
    dtype: torch.dtype = torch.float32,
) -> Evidence2D:
    """The canonical15 evidence of one multi-view frame of OpenPose BODY_25 detections.

    Args:
        frames: one :class:`~mvgnn.data.readers.OpenPoseFrame` per view, in rig order (for
            frame ``f``: ``[views[v][f] for v in range(V)]`` of
            :func:`~mvgnn.data.readers.read_4dassoc_detection_views`).
        mapping: the BODY_25 joint of each canonical joint (see
            :func:`body25_candidate_sources`).
        parse: group each view's candidates into people with the PAF scores
            (:func:`~mvgnn.data.paf_parse.parse_view`): ``keypoint_group`` /
            ``centre_group`` give each candidate's 2D person (``-1`` ungrouped), and the
            centre candidates are the parsed people's centres (their MidHip, else one torso
            length below their neck at half its score: see :func:`_parsed_centre`).
            ``False`` (the default here; :class:`~mvgnn.data.datamodules.ShelfDataModule`
            parses unless told not to): the candidates stay ungrouped (``keypoint_group`` None) and
            the centres are the hip_centre candidates.
        head: :data:`OPENPOSE_HEAD_MODES`, by default ``"ears"`` with ``parse`` and
            ``"mapping"`` without; with ``"ears"`` a parsed person's head_centre candidate is
            the midpoint of its ears (scored by the weaker), or its one ear at half its
            score; ungrouped ears give none.
        parse_options: keyword arguments of :func:`~mvgnn.data.paf_parse.parse_view`.
        ungrouped: with ``parse``, keep the candidates no parsed person took (``False``:
            only the people's, as OpenPose's ``--write_json`` writes them).
        min_score: candidates scoring below it are dropped (0 keeps every candidate); the
            parse sees every candidate.
        source: named in error messages (e.g. the detection folder and frame).
        dtype: of the pixel tables.

    Returns evidence with ``keypoint_person`` / ``centre_person`` unknown (``None``) and in
    ``extras``: ``pafs`` (per view, the 26 raw ``[n_a, n_b]`` numpy PAF matrices of
    :data:`~mvgnn.data.readers.BODY25_PAF_PAIRS`), ``paf_pairs``, and per keypoint
    candidate ``keypoint_source_joint [K]`` (its BODY_25 joint) and
    ``keypoint_source_index [K]`` (its row among that joint's candidates in the file, i.e.
    its row / column in the PAF matrices; both ``-1`` for a constructed midpoint);
    ``centre_source_index [C]`` likewise. Scores are clamped to [0, 1] (OpenPose's can
    exceed 1 slightly).
    """
    from mvgnn.data.paf_parse import parse_view

    if head is None:
        head = "ears" if parse else "mapping"
    if head not in OPENPOSE_HEAD_MODES:
        raise ValueError(
            f"evidence_from_openpose: head {head!r}, expected one of {OPENPOSE_HEAD_MODES}"
        )
    if head == "ears" and not parse:
        raise ValueError("evidence_from_openpose: head 'ears' needs parse=True (ears by person)")
    sources = list(body25_candidate_sources(mapping))
    if head == "ears":
        sources[CANONICAL.index("head_centre")] = CONSTRUCTED
    rule = PeopleRule("body25", tuple(sources))
    num_views = len(frames)
    kp_rows, kp_meta = [], []  # meta: view, canonical joint, source joint, source row, group
    ce_rows, ce_meta = [], []
    pafs = []
    for v, frame in enumerate(frames):
        where = f"{source}: view {v}"
        if len(frame.joints) != BODY25.num_joints:
            raise ValueError(
                f"{where}: {len(frame.joints)} joint candidate arrays, expected "
                f"{BODY25.num_joints} (BODY_25)"
            )
        if len(frame.pafs) != len(BODY25_PAF_PAIRS):
            raise ValueError(
                f"{where}: {len(frame.pafs)} PAF matrices, expected {len(BODY25_PAF_PAIRS)}"
            )
        cands = [
            _as_candidates(frame.joints[b], f"{where}, BODY_25 joint {b} ({BODY25.joints[b]})")
            for b in range(BODY25.num_joints)
        ]
        pafs.append(list(frame.pafs))
        if parse:
            parsed = parse_view(cands, frame.pafs, **dict(parse_options or {}))
            _people_candidates(cands, parsed.people, parsed.person, rule, min_score, v,
                               kp_rows, kp_meta, ce_rows, ce_meta, ungrouped)  # fmt: skip
            continue
        for c, b in enumerate(sources):
            for r in np.flatnonzero(cands[b][:, 2] >= min_score).tolist():
                kp_rows.append(cands[b][r])
                kp_meta.append((v, c, b, r, -1))
        b = sources[HIP_CENTRE]
        for r in np.flatnonzero(cands[b][:, 2] >= min_score).tolist():
            ce_rows.append(cands[b][r])
            ce_meta.append((v, r, -1))
    extras = {"pafs": pafs, "paf_pairs": BODY25_PAF_PAIRS}
    return _candidate_evidence(kp_rows, kp_meta, ce_rows, ce_meta, num_views, extras, parse, dtype)


def _candidate_evidence(kp_rows, kp_meta, ce_rows, ce_meta, num_views: int, extras: dict,
                        grouped: bool, dtype) -> Evidence2D:  # fmt: skip
    """canonical15 evidence of the rows and meta :func:`_people_candidates` appends, with
    ``keypoint_source_joint``, ``keypoint_source_index`` and ``centre_source_index`` added to
    ``extras``; ``grouped``: the candidates carry their 2D person (``keypoint_group``)."""
    if not kp_rows and not ce_rows:
        empty = _empty_evidence(num_views, dtype, extras)
        if grouped:
            empty.keypoint_group = empty.centre_group = torch.zeros(0, dtype=torch.long)
        return empty

    def table(rows) -> torch.Tensor:
        t = torch.as_tensor(np.asarray(rows, dtype=np.float64).reshape(-1, 3), dtype=dtype)
        t[:, 2].clamp_(0.0, 1.0)
        return t

    def column(meta, k) -> torch.Tensor:
        return torch.as_tensor([m[k] for m in meta], dtype=torch.long).reshape(-1)

    extras |= {
        "keypoint_source_joint": column(kp_meta, 2),
        "keypoint_source_index": column(kp_meta, 3),
        "centre_source_index": column(ce_meta, 1),
    }
    return Evidence2D(
        keypoints=table(kp_rows),
        keypoint_view=column(kp_meta, 0),
        keypoint_joint=column(kp_meta, 1),
        centres=table(ce_rows),
        centre_view=column(ce_meta, 0),
        num_views=num_views,
        joints="canonical15",
        extras=extras,
        keypoint_group=column(kp_meta, 4) if grouped else None,
        centre_group=column(ce_meta, 2) if grouped else None,
    )
