"""The centres made per 2D person (see :mod:`mvgnn.data.real_evidence`): :class:`PeopleRule`,
the head, shoulder and hip centres of each parsed or top-down person, and the candidate
rows :func:`_people_candidates` appends for them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mvgnn.data.real_evidence.common import (
    BODY25,
    CANONICAL,
)
from mvgnn.skeletons import get_skeleton

__all__ = [
    "CONSTRUCTED",
    "LONE_EAR_WEIGHT",
    "NECK_CENTRE_WEIGHT",
    "OPENPOSE_HEAD_MODES",
    "PeopleRule",
]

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
