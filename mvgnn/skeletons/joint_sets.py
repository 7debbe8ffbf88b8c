"""The joint sets: :class:`Skeleton` (a name, its ordered joint names, its limbs), the
registered sets (:data:`SKELETONS`, :func:`get_skeleton`; the table is in
:mod:`mvgnn.skeletons`) and :class:`SkeletonError`."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from types import MappingProxyType

__all__ = ["SKELETONS", "Skeleton", "SkeletonError", "get_skeleton"]


class SkeletonError(ValueError):
    """A joint set, a joint name or a pose array that does not fit the requested skeleton."""


@dataclass(frozen=True)
class Skeleton:
    """A named joint set.

    Args:
        name: registry name (``"shelf14"``).
        joints: joint names in array order; unique.
        limbs: pairs ``(a, b)`` of joint indices (drawing / graph edges), ``a != b``.
    """

    name: str
    joints: tuple[str, ...]
    limbs: tuple[tuple[int, int], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "limbs", tuple((int(a), int(b)) for a, b in self.limbs))
        seen: set[str] = set()
        for name in self.joints:
            if name in seen:
                raise SkeletonError(f"skeleton {self.name!r}: joint name {name!r} repeats")
            seen.add(name)
        for k, (a, b) in enumerate(self.limbs):
            if not (0 <= a < len(self.joints) and 0 <= b < len(self.joints)) or a == b:
                raise SkeletonError(
                    f"skeleton {self.name!r}: limb {k} = ({a}, {b}) must join two different "
                    f"joints in 0..{len(self.joints) - 1}"
                )

    @property
    def num_joints(self) -> int:
        return len(self.joints)

    def index(self, joint: str) -> int:
        """The index of joint ``joint``; SkeletonError naming the skeleton if it has none."""
        try:
            return self.joints.index(joint)
        except ValueError:
            raise SkeletonError(f"skeleton {self.name!r} has no joint {joint!r}") from None

    def indices(self, joints: Iterable[str]) -> tuple[int, ...]:
        return tuple(self.index(j) for j in joints)

    def limb_names(self) -> tuple[str, ...]:
        return tuple(f"{self.joints[a]}-{self.joints[b]}" for a, b in self.limbs)


def _limbs_by_name(joints: Sequence[str], pairs: Iterable[tuple[str, str]]):
    return tuple((joints.index(a), joints.index(b)) for a, b in pairs)


def _sided(*parts: str) -> tuple[str, ...]:
    return tuple(f"{side}_{p}" for side in ("left", "right") for p in parts)


# --- joint sets -------------------------------------------------------------------------------

# OpenPose's POSE_BODY_25 order (Nose, Neck, RShoulder, ...) and its 24 rendered bones.
_BODY25 = (
    "nose", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder",
    "left_elbow", "left_wrist", "mid_hip", "right_hip", "right_knee", "right_ankle",
    "left_hip", "left_knee", "left_ankle", "right_eye", "left_eye", "right_ear", "left_ear",
    "left_big_toe", "left_small_toe", "left_heel", "right_big_toe", "right_small_toe",
    "right_heel",
)  # fmt: skip
_BODY25_LIMBS = (
    (1, 8), (1, 2), (1, 5), (2, 3), (3, 4), (5, 6), (6, 7), (8, 9), (9, 10), (10, 11),
    (8, 12), (12, 13), (13, 14), (1, 0), (0, 15), (15, 17), (0, 16), (16, 18), (14, 19),
    (19, 20), (14, 21), (11, 22), (22, 23), (11, 24),
)  # fmt: skip

_COCO17 = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip",
    "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
)  # fmt: skip
# The COCO annotation file's "skeleton" (1-based there).
_COCO17_LIMBS = (
    (15, 13), (13, 11), (16, 14), (14, 12), (11, 12), (5, 11), (6, 12), (5, 6), (5, 7),
    (6, 8), (7, 9), (8, 10), (1, 2), (0, 1), (0, 2), (1, 3), (2, 4), (3, 5), (4, 6),
)  # fmt: skip

# Panoptic joints19: Neck, Nose, BodyCenter, lShoulder..lAnkle, rShoulder..rAnkle,
# lEye, lEar, rEye, rEar. BodyCenter is named mid_hip: it is the pelvis point.
_PANOPTIC19 = (
    "neck", "nose", "mid_hip",
    "left_shoulder", "left_elbow", "left_wrist", "left_hip", "left_knee", "left_ankle",
    "right_shoulder", "right_elbow", "right_wrist", "right_hip", "right_knee", "right_ankle",
    "left_eye", "left_ear", "right_eye", "right_ear",
)  # fmt: skip
# VoxelPose's Panoptic LIMBS (lib/dataset/panoptic.py); the face for the 19-joint set.
_PANOPTIC15_LIMBS = (
    (0, 1), (0, 2), (0, 3), (3, 4), (4, 5), (0, 9), (9, 10), (10, 11), (2, 6), (2, 12),
    (6, 7), (7, 8), (12, 13), (13, 14),
)  # fmt: skip
_PANOPTIC19_LIMBS = (*_PANOPTIC15_LIMBS, (1, 15), (15, 16), (1, 17), (17, 18))

_SHELF14 = (
    "right_ankle", "right_knee", "right_hip", "left_hip", "left_knee", "left_ankle",
    "right_wrist", "right_elbow", "right_shoulder", "left_shoulder", "left_elbow",
    "left_wrist", "bottom_head", "top_head",
)  # fmt: skip
# VoxelPose's Shelf LIMBS (lib/dataset/shelf.py).
_SHELF14_LIMBS = (
    (0, 1), (1, 2), (3, 4), (4, 5), (2, 3), (6, 7), (7, 8), (9, 10), (10, 11), (2, 8),
    (3, 9), (8, 12), (9, 12), (12, 13),
)  # fmt: skip
# 4D-Association's SHELF15 drawBone (src/skel.h): the trunk goes through the mid-hip.
_SHELF15_LIMBS = (
    (0, 1), (1, 2), (2, 8), (2, 14), (3, 4), (3, 9), (3, 14), (4, 5), (6, 7), (7, 8),
    (8, 9), (8, 12), (9, 12), (9, 10), (10, 11), (12, 13),
)  # fmt: skip

# 4D-Association SKEL19, read off its BODY25 -> SKEL19 joint mapping in src/skel.h
# (OpenPose joint i goes to SKEL19 joint m[i], m = 4 1 5 11 15 6 12 16 0 2 7 13 3 8 14 . . 9
# 10 17 . . 18 . .); limbs are its kinematic tree (SkelDef.parent).
_SKEL19 = (
    "mid_hip", "neck", "right_hip", "left_hip", "nose", "right_shoulder", "left_shoulder",
    "right_knee", "left_knee", "right_ear", "left_ear", "right_elbow", "left_elbow",
    "right_ankle", "left_ankle", "right_wrist", "left_wrist", "left_big_toe", "right_big_toe",
)  # fmt: skip
_SKEL19_PARENT = (-1, 0, 0, 0, 1, 1, 1, 2, 3, 4, 4, 5, 6, 7, 8, 11, 12, 14, 13)
_SKEL19_LIMBS = tuple((p, j) for j, p in enumerate(_SKEL19_PARENT) if p >= 0)

# CMU ASF: the root, then the 30 bones in the files' id order; a joint is the bone's end
# point (where forward kinematics puts the tip of the bone), limbs follow :hierarchy.
_CMU_ASF_PARENT = {
    "lhipjoint": "root", "lfemur": "lhipjoint", "ltibia": "lfemur", "lfoot": "ltibia",
    "ltoes": "lfoot", "rhipjoint": "root", "rfemur": "rhipjoint", "rtibia": "rfemur",
    "rfoot": "rtibia", "rtoes": "rfoot", "lowerback": "root", "upperback": "lowerback",
    "thorax": "upperback", "lowerneck": "thorax", "upperneck": "lowerneck",
    "head": "upperneck", "lclavicle": "thorax", "lhumerus": "lclavicle",
    "lradius": "lhumerus", "lwrist": "lradius", "lhand": "lwrist", "lfingers": "lhand",
    "lthumb": "lwrist", "rclavicle": "thorax", "rhumerus": "rclavicle",
    "rradius": "rhumerus", "rwrist": "rradius", "rhand": "rwrist", "rfingers": "rhand",
    "rthumb": "rwrist",
}  # fmt: skip
_CMU_ASF31 = ("root", *_CMU_ASF_PARENT)
_CMU_ASF31_LIMBS = _limbs_by_name(_CMU_ASF31, ((p, c) for c, p in _CMU_ASF_PARENT.items()))

# OpenPose's COCO model (POSE_COCO_BODY_PARTS): COCO-17 reordered, with a neck.
_COCO18 = (
    "nose", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder",
    "left_elbow", "left_wrist", "right_hip", "right_knee", "right_ankle", "left_hip",
    "left_knee", "left_ankle", "right_eye", "left_eye", "right_ear", "left_ear",
)  # fmt: skip
_COCO18_LIMBS = _limbs_by_name(_COCO18, (
    ("neck", "right_shoulder"), ("neck", "left_shoulder"), ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_wrist"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("neck", "right_hip"), ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
    ("neck", "left_hip"), ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("neck", "nose"), ("nose", "right_eye"), ("right_eye", "right_ear"), ("nose", "left_eye"),
    ("left_eye", "left_ear"),
))  # fmt: skip

# Halpe-26 (AlphaPose, RTMPose body8-halpe26): COCO-17, then the top of the head, the neck,
# the mid-hip and the feet. Limbs: mmpose's halpe26 links without the eye-eye and ear-shoulder
# ones, which close loops, and with neck-nose, as OpenPose draws it: a tree.
_FEET = (
    "left_big_toe", "right_big_toe", "left_small_toe", "right_small_toe", "left_heel",
    "right_heel",
)  # fmt: skip
_HALPE26 = (*_COCO17, "top_head", "neck", "mid_hip", *_FEET)
_HALPE26_LIMBS = _limbs_by_name(_HALPE26, (
    ("left_ankle", "left_knee"), ("left_knee", "left_hip"), ("right_ankle", "right_knee"),
    ("right_knee", "right_hip"), ("left_hip", "mid_hip"), ("right_hip", "mid_hip"),
    ("mid_hip", "neck"), ("neck", "top_head"), ("neck", "left_shoulder"),
    ("neck", "right_shoulder"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"), ("nose", "left_eye"),
    ("nose", "right_eye"), ("left_eye", "left_ear"), ("right_eye", "right_ear"),
    ("neck", "nose"), ("left_ankle", "left_big_toe"), ("left_ankle", "left_small_toe"),
    ("left_ankle", "left_heel"), ("right_ankle", "right_big_toe"),
    ("right_ankle", "right_small_toe"), ("right_ankle", "right_heel"),
))  # fmt: skip

# COCO-WholeBody: COCO-17, the feet (left big toe, small toe, heel, then the right ones),
# 68 face landmarks and 21 points of each hand (left, then right).
_WHOLEBODY_FEET = (
    "left_big_toe", "left_small_toe", "left_heel", "right_big_toe", "right_small_toe",
    "right_heel",
)  # fmt: skip
_COCO_WHOLEBODY133 = (
    *_COCO17, *_WHOLEBODY_FEET, *(f"face_{k}" for k in range(68)),
    *(f"left_hand_{k}" for k in range(21)), *(f"right_hand_{k}" for k in range(21)),
)  # fmt: skip
_COCO_WHOLEBODY133_LIMBS = (
    *_COCO17_LIMBS,
    *_limbs_by_name(_COCO_WHOLEBODY133, (
        ("left_ankle", "left_big_toe"), ("left_ankle", "left_small_toe"),
        ("left_ankle", "left_heel"), ("right_ankle", "right_big_toe"),
        ("right_ankle", "right_small_toe"), ("right_ankle", "right_heel"),
        # hand_0, the hand's own wrist point, hangs on the body's wrist so that each hand is
        # part of the body's graph (mmpose links the fingers to the body's wrist instead and
        # leaves hand_0 out)
        ("left_wrist", "left_hand_0"), ("right_wrist", "right_hand_0"),
    )),
    # Each finger from hand_0 through its four points. The face has no published limbs: its
    # 68 landmarks are joined to nothing.
    *(
        (_COCO_WHOLEBODY133.index(f"{side}_hand_{0 if k % 4 == 1 else k - 1}"),
         _COCO_WHOLEBODY133.index(f"{side}_hand_{k}"))
        for side in ("left", "right") for k in range(1, 21)
    ),
)  # fmt: skip

# Human3.6M's 17 joints as the 3D lifting literature uses them (VideoPose3D's order).
_H36M17 = (
    "mid_hip", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee",
    "left_ankle", "spine", "thorax", "neck_nose", "head", "left_shoulder", "left_elbow",
    "left_wrist", "right_shoulder", "right_elbow", "right_wrist",
)  # fmt: skip
_H36M17_PARENT = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15)
_H36M17_LIMBS = tuple((p, j) for j, p in enumerate(_H36M17_PARENT) if p >= 0)

_CANONICAL15 = (
    "shoulder_centre", "head_centre", "hip_centre",
    *_sided("shoulder", "elbow", "wrist", "hip", "knee", "ankle"),
)  # fmt: skip

SKELETONS = MappingProxyType(
    {
        s.name: s
        for s in (
            Skeleton("body25", _BODY25, _BODY25_LIMBS),
            Skeleton("coco17", _COCO17, _COCO17_LIMBS),
            Skeleton("panoptic19", _PANOPTIC19, _PANOPTIC19_LIMBS),
            Skeleton("panoptic15", _PANOPTIC19[:15], _PANOPTIC15_LIMBS),
            Skeleton("shelf14", _SHELF14, _SHELF14_LIMBS),
            Skeleton("shelf15", (*_SHELF14, "mid_hip"), _SHELF15_LIMBS),
            Skeleton("skel19", _SKEL19, _SKEL19_LIMBS),
            Skeleton("cmu_asf31", _CMU_ASF31, _CMU_ASF31_LIMBS),
            Skeleton("canonical15", _CANONICAL15, _PANOPTIC15_LIMBS),
            Skeleton("coco18", _COCO18, _COCO18_LIMBS),
            Skeleton("halpe26", _HALPE26, _HALPE26_LIMBS),
            Skeleton("coco_wholebody133", _COCO_WHOLEBODY133, _COCO_WHOLEBODY133_LIMBS),
            Skeleton("h36m17", _H36M17, _H36M17_LIMBS),
        )
    }
)


def get_skeleton(name: str | Skeleton) -> Skeleton:
    """The registered skeleton ``name`` (a :class:`Skeleton` passes through)."""
    if isinstance(name, Skeleton):
        return name
    try:
        return SKELETONS[name]
    except KeyError:
        raise SkeletonError(
            f"unknown skeleton {name!r}; known: {', '.join(sorted(SKELETONS))}"
        ) from None
