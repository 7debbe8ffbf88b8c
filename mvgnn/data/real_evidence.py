"""Real 2D detections as :class:`~mvgnn.data.frame.Evidence2D` in the canonical15 joint set.

* :func:`evidence_from_openpose`: bottom-up OpenPose BODY_25 candidates (the Shelf files of
  4D-Association, read by :func:`~mvgnn.data.readers.read_4dassoc_detection_views`), mapped
  candidate by candidate: each canonical joint takes the candidates of one BODY_25 joint
  (:data:`mvgnn.data.noise.BODY25_TO_CANONICAL15_CANDIDATES`: limbs by name,
  shoulder_centre <- Neck, hip_centre <- MidHip, head_centre <- one head joint), with the
  hip_centre candidates as the person centres. With ``parse=True`` each view is first parsed
  into people with its PAF scores (:func:`~mvgnn.data.paf_parse.parse_view`): every
  candidate carries its 2D person (``keypoint_group``), head_centre is each person's ear
  midpoint and the person-centre candidates are the parsed people's centres. The PAF
  matrices travel in ``extras`` for whoever wants them.
* :func:`evidence_from_coco`: top-down COCO-17 poses (VoxelPose's ``pred_*.pkl``, read by
  :func:`~mvgnn.data.readers.read_voxelpose_predictions`): each detected person's joints
  become candidates; as the 2D pose groups them, the three centres are that person's
  midpoints (shoulders, hips, ears or the nose), scored by the weaker of the two ends, and
  the person-centre candidates are the hip_centre candidates.
* :func:`evidence_from_people`: a user's top-down people in any of
  :data:`~mvgnn.data.readers.DETECTION_SKELETONS` (read by
  :func:`~mvgnn.data.readers.read_detections`): COCO-17 as above, BODY_25 converted to
  COCO-17 by joint name, canonical15 taken as it is.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from mvgnn.data.frame import Evidence2D
from mvgnn.data.noise import BODY25_TO_CANONICAL15_CANDIDATES
from mvgnn.data.readers import BODY25_PAF_PAIRS, DETECTION_SKELETONS, OpenPoseFrame
from mvgnn.skeletons import get_mapping, get_skeleton

__all__ = [
    "COCO_HEAD_MODES",
    "OPENPOSE_HEAD_MODES",
    "body25_candidate_sources",
    "evidence_from_coco",
    "evidence_from_openpose",
    "evidence_from_people",
    "evidence_from_voxelpose_predictions",
]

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


#: Where :func:`evidence_from_openpose` takes head_centre from: ``"ears"`` each parsed
#: person's ear midpoint (the canonical definition; needs ``parse``), ``"mapping"`` the
#: candidates of the mapping's BODY_25 head joint, one by one.
OPENPOSE_HEAD_MODES = ("ears", "mapping")

_NECK, _MID_HIP = BODY25.index("neck"), BODY25.index("mid_hip")
_EARS = BODY25.indices(("right_ear", "left_ear"))
_SHOULDERS = BODY25.indices(("right_shoulder", "left_shoulder"))
_ELBOWS = BODY25.indices(("right_elbow", "left_elbow"))
# Typical adult lengths (mm): neck to mid-hip, neck to a shoulder, shoulder to elbow. Their
# ratios turn a person's apparent neck-shoulder or upper-arm length into a torso length.
_TORSO_MM, _NECK_SHOULDER_MM, _UPPER_ARM_MM = 500.0, 185.0, 290.0
# A lone ear stands for the ear midpoint (the other ear is hidden because the head is seen
# in profile, where both project close together), but less surely; a neck-derived centre is
# a guess of the hips' place.
LONE_EAR_WEIGHT = 0.5
NECK_CENTRE_WEIGHT = 0.5


def _midpoint(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(x, y, score) midpoint of two candidates, scored by the weaker one."""
    return np.array([(a[0] + b[0]) / 2, (a[1] + b[1]) / 2, min(a[2], b[2])])


def _parsed_head(cands, row) -> tuple[np.ndarray, int, int] | None:
    """A parsed person's head_centre (x, y, score) and its BODY_25 source (joint, row),
    ``-1, -1`` for a midpoint; ``None`` without ears."""
    ears = [(j, int(row[j])) for j in _EARS if row[j] >= 0]
    if len(ears) == 2:
        return _midpoint(cands[ears[0][0]][ears[0][1]], cands[ears[1][0]][ears[1][1]]), -1, -1
    if len(ears) == 1:
        j, r = ears[0]
        point = cands[j][r].copy()
        point[2] *= LONE_EAR_WEIGHT
        return point, j, r
    return None


def _parsed_centre(cands, row) -> tuple[np.ndarray, int, int] | None:
    """A parsed person's centre candidate (x, y, score) and its BODY_25 source (joint, row;
    ``-1, -1`` when constructed): its MidHip, else a point one torso length below its neck
    (the torso length from its neck-shoulder or upper-arm lengths, the longer estimate:
    foreshortening only shortens them); ``None`` if neither. (The hips hang from the MidHip
    in the BODY_25 tree, so a parsed person without a MidHip has no hips either.)"""
    if row[_MID_HIP] >= 0:
        return cands[_MID_HIP][row[_MID_HIP]].copy(), _MID_HIP, int(row[_MID_HIP])
    if row[_NECK] < 0:
        return None
    neck = cands[_NECK][row[_NECK]]
    torso = []
    for shoulder, elbow in zip(_SHOULDERS, _ELBOWS, strict=True):
        if row[shoulder] >= 0:
            s = cands[shoulder][row[shoulder]]
            torso.append(np.linalg.norm(s[:2] - neck[:2]) * _TORSO_MM / _NECK_SHOULDER_MM)
            if row[elbow] >= 0:
                e = cands[elbow][row[elbow]]
                torso.append(np.linalg.norm(e[:2] - s[:2]) * _TORSO_MM / _UPPER_ARM_MM)
    if not torso:
        return None
    # Image down: people stand upright before upright cameras.
    return np.array([neck[0], neck[1] + max(torso), neck[2] * NECK_CENTRE_WEIGHT]), -1, -1


def evidence_from_openpose(
    frames: Sequence[OpenPoseFrame],
    *,
    mapping=None,
    parse: bool = False,
    head: str | None = None,
    parse_options: Mapping | None = None,
    min_score: float = 0.0,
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
    sources = body25_candidate_sources(mapping)
    head_joint = CANONICAL.index("head_centre")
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
        parsed = parse_view(cands, frame.pafs, **dict(parse_options or {})) if parse else None
        for c, b in enumerate(sources):
            if c == head_joint and head == "ears":
                continue
            group = parsed.person[b] if parsed else np.full(len(cands[b]), -1)
            for r in np.flatnonzero(cands[b][:, 2] >= min_score).tolist():
                kp_rows.append(cands[b][r])
                kp_meta.append((v, c, b, r, int(group[r])))
        if parsed is None:
            b = sources[HIP_CENTRE]
            for r in np.flatnonzero(cands[b][:, 2] >= min_score).tolist():
                ce_rows.append(cands[b][r])
                ce_meta.append((v, r, -1))
            pafs.append(list(frame.pafs))
            continue
        for p, row in enumerate(parsed.people):
            found = _parsed_head(cands, row) if head == "ears" else None
            if found is not None and found[0][2] >= min_score:
                kp_rows.append(found[0])
                kp_meta.append((v, head_joint, found[1], found[2], p))
            found = _parsed_centre(cands, row)
            if found is not None and found[0][2] >= min_score:
                ce_rows.append(found[0])
                ce_meta.append((v, found[2] if found[1] == _MID_HIP else -1, p))
        pafs.append(list(frame.pafs))
    extras = {"pafs": pafs, "paf_pairs": BODY25_PAF_PAIRS}
    if not kp_rows and not ce_rows:
        empty = _empty_evidence(num_views, dtype, extras)
        if parse:
            empty.keypoint_group = empty.centre_group = torch.zeros(0, dtype=torch.long)
        return empty

    def table(rows) -> torch.Tensor:
        t = torch.as_tensor(np.asarray(rows, dtype=np.float64).reshape(-1, 3), dtype=dtype)
        t[:, 2].clamp_(0.0, 1.0)
        return t

    def column(meta, k) -> torch.Tensor:
        return torch.as_tensor([m[k] for m in meta], dtype=torch.long)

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
        keypoint_group=column(kp_meta, 4) if parse else None,
        centre_group=column(ce_meta, 2) if parse else None,
    )


#: How :func:`evidence_from_coco` places head_centre: ``"ears"`` the ear midpoint (the
#: canonical definition), ``"nose"`` the nose, ``"auto"`` the ear midpoint where both ears
#: score at least ``ear_min_score``, else the nose.
COCO_HEAD_MODES = ("ears", "nose", "auto")


def _coco_to_canonical(pose: np.ndarray, head: str, ear_min_score: float) -> np.ndarray:
    """``[P, 17, 3]`` COCO (x, y, score) -> ``[P, 15, 3]`` canonical15."""
    idx = COCO17.indices

    def mid(a: str, b: str) -> np.ndarray:
        pa, pb = pose[:, COCO17.index(a)], pose[:, COCO17.index(b)]
        xy = (pa[:, :2] + pb[:, :2]) / 2
        return np.concatenate([xy, np.minimum(pa[:, 2:], pb[:, 2:])], axis=1)

    ears = mid("left_ear", "right_ear")
    nose = pose[:, COCO17.index("nose")]
    if head == "ears":
        head_centre = ears
    elif head == "nose":
        head_centre = nose
    else:
        both = ears[:, 2:] >= ear_min_score
        head_centre = np.where(both, ears, nose)
    centres = [mid("left_shoulder", "right_shoulder"), head_centre, mid("left_hip", "right_hip")]
    limbs = pose[:, list(idx(CANONICAL.joints[3:]))]
    return np.concatenate([np.stack(centres, axis=1), limbs], axis=1)


def evidence_from_coco(
    preds: Sequence[np.ndarray],
    *,
    head: str = "auto",
    ear_min_score: float = 0.3,
    min_score: float = 0.0,
    source: str = "coco",
    dtype: torch.dtype = torch.float32,
) -> Evidence2D:
    """The canonical15 evidence of top-down COCO-17 poses, one array ``[P_v, 17, 3]``
    (x px, y px, score) per view.

    Each detected person gives 15 candidates (fewer with ``min_score`` > 0): the 12 limb
    joints as detected, shoulder_centre and hip_centre the midpoints of its shoulders and
    hips, head_centre by ``head`` (:data:`COCO_HEAD_MODES`); a midpoint scores the minimum
    of its two ends. The centres are the hip_centre candidates. ``extras["keypoint_group"]
    [K]`` and ``extras["centre_group"] [C]`` give the detection index within its view (so
    :class:`~mvgnn.data.heatmaps.SigmaRule` sizes its Gaussians by the detection's extent),
    as do the ``keypoint_group`` / ``centre_group`` fields; ``keypoint_person`` stays
    unknown (``None``): a detection is not a ground-truth person.
    """
    if head not in COCO_HEAD_MODES:
        raise ValueError(f"evidence_from_coco: head {head!r}, expected one of {COCO_HEAD_MODES}")
    people = []
    for v, pred in enumerate(preds):
        where = f"{source}: view {v}"
        pose = np.asarray(pred, dtype=np.float64)
        if pose.ndim != 3 or pose.shape[1:] != (COCO17.num_joints, 3):
            raise ValueError(
                f"{where}: poses have shape {pose.shape}, expected [P, 17, 3] (COCO-17 x, y, score)"
            )
        if not np.isfinite(pose).all():
            raise ValueError(f"{where}: a pose has a NaN or infinite value")
        people.append(_coco_to_canonical(pose, head, ear_min_score))  # [P, 15, 3]
    return _people_evidence(people, min_score, dtype)


def _people_evidence(people: Sequence[np.ndarray], min_score: float, dtype) -> Evidence2D:
    """canonical15 evidence of 2D people, one ``[P_v, 15, 3]`` (x, y, score) array per view:
    each joint scoring at least ``min_score`` a candidate grouped by its person's index in
    the view (``keypoint_group``, also in ``extras`` for
    :class:`~mvgnn.data.heatmaps.SigmaRule`), the hip_centre candidates the centres."""
    rows, views, joints, groups = [], [], [], []
    for v, pose in enumerate(people):
        person, joint = np.meshgrid(
            np.arange(pose.shape[0]), np.arange(CANONICAL.num_joints), indexing="ij"
        )
        flat = pose.reshape(-1, 3)
        keep = flat[:, 2] >= min_score
        rows.append(flat[keep])
        views.append(np.full(int(keep.sum()), v))
        joints.append(joint.reshape(-1)[keep])
        groups.append(person.reshape(-1)[keep])
    if not rows:
        empty = _empty_evidence(0, dtype, {})
        empty.keypoint_group = empty.centre_group = torch.zeros(0, dtype=torch.long)
        return empty
    table = torch.as_tensor(np.concatenate(rows).reshape(-1, 3), dtype=dtype)
    table[:, 2].clamp_(0.0, 1.0)
    keypoint_view = torch.as_tensor(np.concatenate(views), dtype=torch.long)
    keypoint_joint = torch.as_tensor(np.concatenate(joints), dtype=torch.long)
    keypoint_group = torch.as_tensor(np.concatenate(groups), dtype=torch.long)
    is_centre = keypoint_joint == HIP_CENTRE
    extras = {"keypoint_group": keypoint_group, "centre_group": keypoint_group[is_centre]}
    return _with_centres(table, keypoint_view, keypoint_joint, len(people), extras, keypoint_group)


def evidence_from_voxelpose_predictions(
    predictions: Mapping[tuple[int, int], np.ndarray],
    frame: int,
    cameras: Sequence[int],
    **kwargs,
) -> Evidence2D:
    """:func:`evidence_from_coco` of one frame of
    :func:`~mvgnn.data.readers.read_voxelpose_predictions` (``{(frame, camera): [P, 17, 3]}``),
    views in the order of ``cameras``; a camera with no entry has no detections."""
    empty = np.zeros((0, COCO17.num_joints, 3))
    preds = [predictions.get((frame, camera), empty) for camera in cameras]
    kwargs.setdefault("source", f"VoxelPose predictions, frame {frame}")
    return evidence_from_coco(preds, **kwargs)


# The smallest positive score: the threshold that drops exactly the score-0 joints.
_ANY_SCORE = float(np.nextafter(0.0, 1.0))


def evidence_from_people(
    people_per_view: Sequence[np.ndarray],
    skeleton: str,
    *,
    min_score: float = 0.05,
    source: str = "detections",
    dtype: torch.dtype = torch.float32,
) -> Evidence2D:
    """The canonical15 evidence of detected 2D people, one array ``[P_v, J, 3]`` (x px,
    y px, score) per view, all in ``skeleton``.

    * ``coco17``: :func:`evidence_from_coco` (midpoint centres, ``head="auto"``).
    * ``body25``: each person converted to COCO-17 by joint name
      (:func:`mvgnn.skeletons.get_mapping` ``("body25_to_coco17")``), then as ``coco17``.
    * ``canonical15``: the joints as candidates directly.

    Joints scoring below ``min_score`` are dropped, and so is every joint scoring 0 even with
    ``min_score=0`` (score 0 means "not detected": OpenPose writes (0, 0, 0)); a midpoint
    scores the weaker of its ends, so one built from a dropped joint is dropped too (no
    hip_centre halfway to the origin). Every candidate carries its person's index in its view
    (``keypoint_group`` / ``centre_group``, also in ``extras`` as for
    :func:`evidence_from_coco`); the person-centre candidates are the hip_centre candidates.
    Scores are clamped to [0, 1].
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
        people.append(pose)
    threshold = max(float(min_score), _ANY_SCORE)
    if skeleton == "body25":
        people = [get_mapping("body25_to_coco17")(pose) for pose in people]
        skeleton = "coco17"
    if skeleton == "coco17":
        return evidence_from_coco(people, min_score=threshold, source=source, dtype=dtype)
    for v, pose in enumerate(people):
        if not np.isfinite(pose).all():
            raise ValueError(f"{source}: view {v}: a pose has a NaN or infinite value")
    return _people_evidence(people, threshold, dtype)
