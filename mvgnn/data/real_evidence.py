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
from dataclasses import dataclass

import numpy as np
import torch

from mvgnn.data.frame import Evidence2D
from mvgnn.data.noise import BODY25_TO_CANONICAL15_CANDIDATES
from mvgnn.data.readers import BODY25_PAF_PAIRS, DETECTION_SKELETONS, OpenPoseFrame
from mvgnn.skeletons import get_skeleton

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


#: A canonical joint that no single source joint gives: it is made per 2D person.
CONSTRUCTED = -1


@dataclass(frozen=True)
class PeopleRule:
    """How the canonical15 candidates of 2D people come from a 2D skeleton's joints, by
    joint name: one rule for PAF-parsed OpenPose candidates (the Shelf evaluation path) and
    for a user's top-down people in any skeleton (:func:`evidence_from_people`).

    * Each canonical joint with a source joint (``sources[c] >= 0``) takes every candidate of
      that joint: the 12 limb joints by name, ``shoulder_centre`` <- ``neck`` and
      ``hip_centre`` <- ``mid_hip`` where the skeleton has them (BODY_25, COCO-18, Halpe-26).
    * The others (:data:`CONSTRUCTED`) are made per person: ``shoulder_centre`` and
      ``hip_centre`` as the midpoints of the two shoulders / hips, ``head_centre`` as the
      midpoint of the ears, or one ear at :data:`LONE_EAR_WEIGHT` of its score (the head
      seen in profile, where the ears project close together).
    * A person's centre candidate is its hip_centre; without one, a point one torso length
      below its shoulder_centre at :data:`NECK_CENTRE_WEIGHT` of its score (see
      :func:`_torso_below`).

    Attributes:
        skeleton: the 2D joint set.
        sources: per canonical joint, the skeleton's joint index or :data:`CONSTRUCTED`.
    """

    skeleton: str
    sources: tuple[int, ...]

    @classmethod
    def by_name(cls, skeleton: str) -> PeopleRule:
        """The rule of ``skeleton`` (any 2D set of :mod:`mvgnn.skeletons` with shoulders,
        hips and the limb joints)."""
        skel = get_skeleton(skeleton)
        present = {"shoulder_centre": "neck", "hip_centre": "mid_hip"}
        sources = []
        for joint in CANONICAL.joints:
            name = present.get(joint, joint)
            sources.append(skel.index(name) if name in skel.joints else CONSTRUCTED)
        return cls(skel.name, tuple(sources))

    def with_sources(self, sources: Sequence[int]) -> PeopleRule:
        return PeopleRule(self.skeleton, tuple(int(b) for b in sources))


def _joint(skel, name: str) -> int | None:
    return skel.index(name) if name in skel.joints else None


def _found(cands, row, joint: int | None) -> np.ndarray | None:
    """The person's candidate of ``joint`` (a copy), ``None`` if it has none."""
    if joint is None or joint == CONSTRUCTED or row[joint] < 0:
        return None
    return cands[joint][row[joint]]


def _person_head(cands, row, skel) -> tuple[np.ndarray, int, int] | None:
    """A person's head_centre (x, y, score) and its source (joint, row), ``-1, -1`` for a
    midpoint; ``None`` without ears."""
    ears = [(j, int(row[j])) for j in (_joint(skel, "right_ear"), _joint(skel, "left_ear"))
            if j is not None and row[j] >= 0]  # fmt: skip
    if len(ears) == 2:
        return _midpoint(cands[ears[0][0]][ears[0][1]], cands[ears[1][0]][ears[1][1]]), -1, -1
    if len(ears) == 1:
        j, r = ears[0]
        point = cands[j][r].copy()
        point[2] *= LONE_EAR_WEIGHT
        return point, j, r
    return None


def _person_midpoint(cands, row, skel, pair: tuple[str, str]) -> np.ndarray | None:
    a, b = (_found(cands, row, _joint(skel, name)) for name in pair)
    return None if a is None or b is None else _midpoint(a, b)


def _torso_below(neck: np.ndarray, cands, row, skel) -> np.ndarray | None:
    """A point one torso length below ``neck`` (image down: people stand upright before
    upright cameras), the torso length from the person's neck-shoulder or upper-arm lengths,
    the longer estimate (foreshortening only shortens them); ``None`` without a shoulder."""
    torso = []
    for side in ("right", "left"):
        s = _found(cands, row, _joint(skel, f"{side}_shoulder"))
        if s is None:
            continue
        torso.append(np.linalg.norm(s[:2] - neck[:2]) * _TORSO_MM / _NECK_SHOULDER_MM)
        e = _found(cands, row, _joint(skel, f"{side}_elbow"))
        if e is not None:
            torso.append(np.linalg.norm(e[:2] - s[:2]) * _TORSO_MM / _UPPER_ARM_MM)
    if not torso:
        return None
    return np.array([neck[0], neck[1] + max(torso), neck[2] * NECK_CENTRE_WEIGHT])


def _people_candidates(
    cands, people, person_of, rule: PeopleRule, min_score: float, v: int,
    kp_rows, kp_meta, ce_rows, ce_meta, ungrouped: bool = True,
) -> None:  # fmt: skip
    """Append one view's canonical15 candidates to ``kp_rows`` / ``kp_meta`` (view, canonical
    joint, source joint, source row, person) and its person-centre candidates to ``ce_rows``
    / ``ce_meta`` (view, source row or -1, person), by ``rule``.

    Args:
        cands: per joint of ``rule.skeleton``, its candidates ``[n_j, 3]`` (x px, y px,
            score) in the view.
        people: ``[N, J]`` each person's candidate row per joint, ``-1`` for none.
        person_of: per joint ``[n_j]``, the person of each candidate, ``-1`` ungrouped.
        ungrouped: keep the ungrouped candidates.
    """
    skel = get_skeleton(rule.skeleton)
    head, shoulders, hips = (CANONICAL.index(j) for j in
                             ("head_centre", "shoulder_centre", "hip_centre"))  # fmt: skip
    for c, b in enumerate(rule.sources):
        if b == CONSTRUCTED:
            continue
        keep = cands[b][:, 2] >= min_score
        if not ungrouped:
            keep &= np.asarray(person_of[b]) >= 0
        for r in np.flatnonzero(keep).tolist():
            kp_rows.append(cands[b][r])
            kp_meta.append((v, c, b, r, int(person_of[b][r])))
    for p, row in enumerate(people):
        made = {}
        if rule.sources[shoulders] == CONSTRUCTED:
            made[shoulders] = _person_midpoint(
                cands, row, skel, ("right_shoulder", "left_shoulder")
            )
        if rule.sources[head] == CONSTRUCTED:
            made[head] = _person_head(cands, row, skel)
        if rule.sources[hips] == CONSTRUCTED:
            made[hips] = _person_midpoint(cands, row, skel, ("right_hip", "left_hip"))
        for c, found in sorted(made.items()):
            if isinstance(found, tuple):
                found, b, r = found
            else:
                b = r = -1
            if found is not None and found[2] >= min_score:
                kp_rows.append(found)
                kp_meta.append((v, c, b, r, p))
        centre, r = _found(cands, row, rule.sources[hips]), -1
        if centre is not None:
            centre, r = centre.copy(), int(row[rule.sources[hips]])
        elif rule.sources[hips] == CONSTRUCTED:
            centre = made[hips]
        if centre is None:
            neck = _found(cands, row, rule.sources[shoulders])
            neck = made.get(shoulders) if neck is None else neck
            centre = None if neck is None else _torso_below(neck, cands, row, skel)
        if centre is not None and centre[2] >= min_score:
            ce_rows.append(centre)
            ce_meta.append((v, r, p))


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
