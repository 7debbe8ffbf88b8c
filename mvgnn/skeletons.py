"""Joint sets (skeletons) and the named mappings between them.

A :class:`Skeleton` is a name, an ordered tuple of joint names and a tuple of limbs (pairs of
joint indices). Joint names share one vocabulary across sets (``left_shoulder``,
``right_knee``, ``mid_hip``, ...), so a mapping that only reorders joints is written by name.

Registered sets (:func:`get_skeleton`):

=====================  ===  ===================================================================
name                   J    what it is
=====================  ===  ===================================================================
``body25``             25   OpenPose BODY_25 (the Shelf detections in ``shelf/4d_association``)
``coco17``             17   COCO keypoints (VoxelPose's and mmpose's 2D detectors)
``panoptic19``         19   CMU Panoptic ``joints19`` ("coco19"; joint 2 is the body centre)
``panoptic15``         15   the first 15 of ``panoptic19``, as VoxelPose evaluates Panoptic
``shelf14``            14   Shelf / Campus ground truth (``actorsGT.mat``)
``shelf15``            15   ``shelf14`` + mid-hip: 4D-Association's SHELF15 (its gt.txt layout)
``skel19``             19   4D-Association's SKEL19 (``src/skel.h``), the layout of ``skel.txt``
``cmu_asf31``          31   CMU mocap ASF: the root and the end point of each of the 30 bones
``coco18``             18   OpenPose's COCO model (``POSE_COCO_BODY_PARTS``): COCO-17 + neck
``halpe26``            26   Halpe-26 (AlphaPose, RTMPose): COCO-17 + top head, neck, mid-hip,
                            6 foot points
``coco_wholebody133``  133  COCO-WholeBody: COCO-17 + 6 foot points, 68 face landmarks
                            (``face_0..67``), 21 points per hand (``left_hand_0..20``, then
                            ``right_hand_0..20``; ``_0`` is the hand's wrist point)
``h36m17``             17   Human3.6M's 17 joints in VideoPose3D's order (``mid_hip`` first)
``canonical15``        15   mvgnn's pose-bank set (below)
=====================  ===  ===================================================================

The canonical 15-joint set (``canonical15``) is the Panoptic-15 layout with its three
trunk points replaced by points that every source defines, so that a pose bank mixing CMU
mocap, Panoptic and Shelf poses means the same thing everywhere:

* ``shoulder_centre`` (index 0, the "neck"): the midpoint of the two shoulders;
* ``head_centre`` (1): the centre of the head: the midpoint of the ears (COCO, BODY_25,
  Panoptic, SKEL19), of Shelf's bottom- and top-head, or of CMU's ``head`` bone (from the
  top of ``upperneck`` to the crown);
* ``hip_centre`` (2, the root): the midpoint of the two hip joints;
* then left shoulder, elbow, wrist, hip, knee, ankle (3..8) and the right ones (9..14).

Mappings are functions on arrays ``[..., J, C]`` (numpy arrays or torch tensors, ``C`` = 2 or
3; the result has the input's type and dtype), each registered under a name
(:func:`get_mapping`) so that a result can say which one produced it. Reorderings and
midpoints are exact; the head constructions of VoxelPose and 4D-Association are replicated
as published (3D only, world z up, millimetres). Nothing here is fitted to Shelf ground truth.

Every 3D estimator outputs ``canonical15`` poses; :data:`OUTPUT_SKELETONS` names, for each
skeleton a user may ask for instead (``mvgnn-infer output_skeleton=...``), the mapping from
``canonical15`` (:func:`output_mapping`). These copy the joints of the same name, stand the
centres in for the target's trunk joints (``neck`` = shoulder centre, ``mid_hip`` = hip
centre, ...) and leave NaN what ``canonical15`` does not know (nose, eyes, ears, feet); each
mapping's ``note`` lists how every joint that is not copied is made.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

__all__ = [
    "MAPPINGS",
    "OUTPUT_SKELETONS",
    "SKELETONS",
    "JointMapping",
    "Skeleton",
    "SkeletonError",
    "by_name",
    "coco2shelf3D",
    "get_mapping",
    "get_skeleton",
    "mid_hip",
    "output_mapping",
]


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


# --- array helpers: numpy or torch, whichever came in -----------------------------------------


def _is_torch(x) -> bool:
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)


def _as_poses(x, skeleton: Skeleton, dims: tuple[int, ...], what: str):
    if not _is_torch(x):
        x = np.asarray(x)
        if not np.issubdtype(x.dtype, np.floating):
            x = x.astype(np.float64)
    shape = tuple(x.shape)
    if len(shape) < 2 or shape[-2] != skeleton.num_joints or shape[-1] not in dims:
        raise SkeletonError(
            f"{what}: poses have shape {shape}, expected [..., {skeleton.num_joints}, "
            f"{' or '.join(map(str, dims))}] ({skeleton.name})"
        )
    if _is_torch(x) and not x.is_floating_point():
        x = x.double()
    return x


def _stack(columns: Sequence, like):
    if _is_torch(like):
        return sys.modules["torch"].stack(list(columns), dim=-2)
    return np.stack(columns, axis=-2)


def _const(values, like):
    if _is_torch(like):
        return like.new_tensor(values)
    return np.asarray(values, dtype=like.dtype)


def _cross(a, b):
    if _is_torch(a):
        return sys.modules["torch"].linalg.cross(a, b, dim=-1)
    return np.cross(a, b)


def _normalized(v):
    """``v`` over its length; a zero vector stays zero, as Eigen's ``normalized()`` does."""
    if _is_torch(v):
        torch = sys.modules["torch"]
        norm = torch.linalg.vector_norm(v, dim=-1, keepdim=True)
        return v / torch.where(norm > 0, norm, torch.ones_like(norm))
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(norm > 0, norm, 1.0)


def _nan_like(column):
    return column * float("nan")


def _mid(x, a: int, b: int):
    return (x[..., a, :] + x[..., b, :]) / 2


# --- mappings ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointMapping:
    """A named mapping ``[..., J_source, C] -> [..., J_target, C]``.

    Args:
        name: registry name, quoted by results (``"coco17_to_shelf14_voxelpose"``).
        source, target: skeleton names.
        function: the mapping on validated arrays.
        dims: the coordinate sizes ``C`` it accepts (the head constructions need 3D).
        exact: True when every output joint is a source joint or a midpoint of two;
            False when some are constructed (interpolated heads), stood in for by another
            point (the shoulder centre as a neck) or missing (NaN).
        note: how the non-exact joints are made.
    """

    name: str
    source: str
    target: str
    function: Callable
    dims: tuple[int, ...] = (2, 3)
    exact: bool = True
    note: str = ""

    def __call__(self, poses):
        """Map ``poses [..., J_source, C]`` to ``[..., J_target, C]`` (same array type)."""
        x = _as_poses(poses, get_skeleton(self.source), self.dims, f"mapping {self.name!r}")
        return self.function(x)


_MAPPINGS: dict[str, JointMapping] = {}
MAPPINGS = MappingProxyType(_MAPPINGS)


def _register(name, source, target, *, dims=(2, 3), exact=True, note=""):
    def wrap(function):
        _MAPPINGS[name] = JointMapping(name, source, target, function, dims, exact, note)
        return function

    return wrap


def get_mapping(name: str | JointMapping) -> JointMapping:
    """The registered mapping ``name`` (see :data:`MAPPINGS`)."""
    if isinstance(name, JointMapping):
        return name
    try:
        return _MAPPINGS[name]
    except KeyError:
        raise SkeletonError(
            f"unknown joint mapping {name!r}; known: {', '.join(sorted(_MAPPINGS))}"
        ) from None


def by_name(source: str | Skeleton, target: str | Skeleton) -> tuple[int, ...]:
    """Indices into ``source`` of the joints of ``target``, matched by joint name."""
    src, dst = get_skeleton(source), get_skeleton(target)
    missing = [j for j in dst.joints if j not in src.joints]
    if missing:
        raise SkeletonError(f"skeleton {src.name!r} lacks joints {missing} of {dst.name!r}")
    return src.indices(dst.joints)


def mid_hip(poses, skeleton: str | Skeleton):
    """The mid-hip (pelvis root) ``[..., C]`` of ``poses [..., J, C]``.

    The skeleton's own ``mid_hip`` joint where it has one (BODY_25, Panoptic, SKEL19,
    SHELF15), else the midpoint of its two hips (COCO-17, Shelf-14, CMU's hip-joint ends,
    canonical ``hip_centre``).
    """
    skel = get_skeleton(skeleton)
    x = _as_poses(poses, skel, (2, 3), f"mid_hip ({skel.name})")
    for joint in ("mid_hip", "hip_centre"):
        if joint in skel.joints:
            return x[..., skel.index(joint), :]
    hips = ("lhipjoint", "rhipjoint") if skel.name == "cmu_asf31" else ("left_hip", "right_hip")
    return _mid(x, *skel.indices(hips))


def _reorder(source: str, target: str):
    index = list(by_name(source, target))
    return lambda x: x[..., index, :]


def _by_name_or_nan(source: str, target: str, stand_ins=None):
    """A mapping ``[..., J_source, C] -> [..., J_target, C]`` for a target with joints the
    source lacks: a joint named in ``stand_ins`` is the source joint named there (a name) or
    the midpoint of two (a pair of names); any other joint is copied by name where the
    source has it and NaN where it has not."""
    src, dst = get_skeleton(source), get_skeleton(target)
    stand_ins = dict(stand_ins or {})
    plan = []  # per target joint: (k,) copy, (a, b) midpoint, () NaN
    for joint in dst.joints:
        if joint in stand_ins:
            made = stand_ins[joint]
            plan.append(src.indices((made,) if isinstance(made, str) else made))
        elif joint in src.joints:
            plan.append((src.index(joint),))
        else:
            plan.append(())

    def function(x):
        columns = []
        for index in plan:
            if len(index) == 2:
                columns.append(_mid(x, *index))
            elif index:
                columns.append(x[..., index[0], :])
            else:
                columns.append(_nan_like(x[..., 0, :]))
        return _stack(columns, x)

    return function


def _to_canonical(source: str, shoulders, ears_or_head, hips, limbs):
    """A canonical15 mapping from index pairs for the three centres and the 12 limb joints."""
    limb_index = list(get_skeleton(source).indices(limbs))

    def function(x):
        centres = [_mid(x, *shoulders), _mid(x, *ears_or_head), _mid(x, *hips)]
        return _stack([*centres, *(x[..., k, :] for k in limb_index)], x)

    return function


_CANONICAL_LIMBS = _CANONICAL15[3:]

_COCO_TO_SHELF_LIMBS = [16, 14, 12, 11, 13, 15, 10, 8, 6, 5, 7, 9]


@_register(
    "coco17_to_shelf14_voxelpose",
    "coco17",
    "shelf14",
    dims=(3,),
    exact=False,
    note="VoxelPose Shelf.coco2shelf3D: bottom/top head blended from the shoulder centre, "
    "nose and ear centre (z up)",
)
def coco2shelf3D(coco_pose):  # VoxelPose's name, kept so that it can be found
    """COCO-17 -> Shelf-14 exactly as VoxelPose ``lib/dataset/shelf.py::coco2shelf3D``.

    ``coco_pose [..., 17, 3]`` (mm, world z up) -> ``[..., 14, 3]``. The 12 limb joints are
    copied; with ``S`` = shoulder centre, ``E`` = ear centre, ``N`` = nose,
    ``hb = (S + E) / 2`` and ``ht = 2 E - hb``::

        bottom_head = 0.75 (S + 0.5 (N - S)) + 0.25 hb
        top_head    = 0.75 (S + (N - S) * (0.75, 0.75, 1.5)) + 0.25 ht

    evaluated in VoxelPose's operation order. (mmpose and mvpose carry the same function.)
    """
    x = _as_poses(coco_pose, get_skeleton("coco17"), (3,), "coco2shelf3D")
    limbs = x[..., _COCO_TO_SHELF_LIMBS, :]
    nose = x[..., 0, :]
    mid_sho = (x[..., 5, :] + x[..., 6, :]) / 2
    head_center = (x[..., 3, :] + x[..., 4, :]) / 2
    head_bottom = (mid_sho + head_center) / 2
    head_top = head_bottom + (head_center - head_bottom) * 2
    # VoxelPose starts both from the shoulder centre, written as (R-shoulder + L-shoulder) / 2.
    start = (limbs[..., 8, :] + limbs[..., 9, :]) / 2
    top = start + (nose - start) * _const([0.75, 0.75, 1.5], x)
    bottom = start + (nose - start) * _const([0.5, 0.5, 0.5], x)
    alpha = 0.75
    top = top * alpha + head_top * (1 - alpha)
    bottom = bottom * alpha + head_bottom * (1 - alpha)
    return _stack([*(limbs[..., k, :] for k in range(12)), bottom, top], x)


_register("body25_to_coco17", "body25", "coco17", note="by joint name")(
    _reorder("body25", "coco17")
)
# The 2D detectors' other layouts all hold COCO-17's joints under the same names.
for _source in ("coco18", "halpe26", "coco_wholebody133"):
    _register(f"{_source}_to_coco17", _source, "coco17", note="by joint name")(
        _reorder(_source, "coco17")
    )


@_register(
    "body25_to_shelf14_voxelpose",
    "body25",
    "shelf14",
    dims=(3,),
    exact=False,
    note="body25_to_coco17, then coco17_to_shelf14_voxelpose",
)
def _body25_to_shelf14(x):
    return coco2shelf3D(_MAPPINGS["body25_to_coco17"](x))


_SKEL19_TO_SHELF15 = [13, 7, 2, 3, 8, 14, 15, 11, 5, 6, 12, 16, 1, 4, 0]
# 4D-Association's head offsets are 0.125 m along the face direction and 0.145 m up.
_FOURDA_FACE_MM = 125.0
_FOURDA_UP_MM = 145.0


def _fourda_head(shoulder_r, shoulder_l, neck, pelvis, shoulder_centre, head_centre):
    """4D-Association's head: bottom = midpoint of shoulder centre and ear centre; top =
    bottom + 125 mm along (neck - pelvis) x (R-shoulder - L-shoulder) + 145 mm along z (a
    degenerate, zero cross product adds nothing, as in Eigen)."""
    face = _normalized(_cross(neck - pelvis, shoulder_r - shoulder_l))
    bottom = shoulder_centre + (head_centre - shoulder_centre) * 0.5
    top = bottom + face * _FOURDA_FACE_MM + _const([0.0, 0.0, 1.0], bottom) * _FOURDA_UP_MM
    return bottom, top


@_register(
    "skel19_to_shelf15_4da",
    "skel19",
    "shelf15",
    dims=(3,),
    exact=False,
    note="4D-Association evaluate_shelf MappingToShelf: bottom head between shoulder and "
    "ear centres, top head 125 mm along the face normal + 145 mm up",
)
def _skel19_to_shelf15(x):
    """SKEL19 -> SHELF15 exactly as 4D-Association ``evaluate_shelf/main.cpp::MappingToShelf``
    (its 0.125 m / 0.145 m head offsets converted to mm)."""
    out = x[..., _SKEL19_TO_SHELF15, :]
    bottom, top = _fourda_head(
        shoulder_r=out[..., 8, :],
        shoulder_l=out[..., 9, :],
        neck=out[..., 12, :],  # still SKEL19's neck when the face direction is taken
        pelvis=out[..., 14, :],
        shoulder_centre=_mid(x, 5, 6),
        head_centre=_mid(x, 9, 10),
    )
    columns = [out[..., k, :] for k in range(15)]
    columns[12], columns[13] = bottom, top
    return _stack(columns, x)


@_register(
    "skel19_to_shelf14_4da",
    "skel19",
    "shelf14",
    dims=(3,),
    exact=False,
    note="skel19_to_shelf15_4da without the mid-hip",
)
def _skel19_to_shelf14(x):
    return _skel19_to_shelf15(x)[..., :14, :]


_skel19_to_coco17 = _register(
    "skel19_to_coco17",
    "skel19",
    "coco17",
    exact=False,
    note="by joint name; SKEL19 has no eyes: they are NaN",
)(_by_name_or_nan("skel19", "coco17"))


@_register(
    "skel19_to_shelf14_voxelpose",
    "skel19",
    "shelf14",
    dims=(3,),
    exact=False,
    note="skel19_to_coco17, then coco17_to_shelf14_voxelpose (which does not use the eyes)",
)
def _skel19_to_shelf14_voxelpose(x):
    return coco2shelf3D(_skel19_to_coco17(x))


_register("panoptic19_to_panoptic15", "panoptic19", "panoptic15", note="the first 15 joints")(
    _reorder("panoptic19", "panoptic15")
)


def _register_canonical(source, shoulders, head, hips, note):
    skel = get_skeleton(source)
    _register(f"{source}_to_canonical15", source, "canonical15", note=note)(
        _to_canonical(
            source, skel.indices(shoulders), skel.indices(head), skel.indices(hips),
            _CANONICAL_LIMBS,
        )
    )  # fmt: skip


_SHOULDERS = ("left_shoulder", "right_shoulder")
_HIPS = ("left_hip", "right_hip")
_EARS = ("left_ear", "right_ear")
_EAR_NOTE = "head centre = ear midpoint; shoulder and hip centres = midpoints"
for _source in (
    "panoptic19",
    "body25",
    "coco17",
    "skel19",
    "coco18",
    "halpe26",
    "coco_wholebody133",
):
    _register_canonical(_source, _SHOULDERS, _EARS, _HIPS, _EAR_NOTE)
_register_canonical(
    "shelf14",
    _SHOULDERS,
    ("bottom_head", "top_head"),
    _HIPS,
    "head centre = midpoint of bottom and top head; shoulder and hip centres = midpoints",
)


@_register(
    "cmu_asf31_to_canonical15",
    "cmu_asf31",
    "canonical15",
    note="shoulder = end of clavicle, elbow = humerus, wrist = radius, hip = hipjoint, knee "
    "= femur, ankle = tibia; head centre = middle of the head bone (upperneck end to crown)",
)
def _cmu_to_canonical(x):
    skel = get_skeleton("cmu_asf31")
    bone = {"shoulder": "clavicle", "elbow": "humerus", "wrist": "radius"}
    bone |= {"hip": "hipjoint", "knee": "femur", "ankle": "tibia"}
    # canonical "left_knee" is the end of CMU's "lfemur", and so on.
    index = [skel.index(j[0] + bone[j.split("_", 1)[1]]) for j in _CANONICAL_LIMBS]
    centres = [
        _mid(x, *skel.indices(("lclavicle", "rclavicle"))),
        _mid(x, *skel.indices(("upperneck", "head"))),
        _mid(x, *skel.indices(("lhipjoint", "rhipjoint"))),
    ]
    return _stack([*centres, *(x[..., k, :] for k in index)], x)


@_register(
    "canonical15_to_shelf14_4da",
    "canonical15",
    "shelf14",
    dims=(3,),
    exact=False,
    note="limb joints copied; bottom and top head by 4D-Association's rule, with the "
    "shoulder centre as its neck",
)
def _canonical_to_shelf14(x):
    skel = get_skeleton("canonical15")
    out = x[..., list(skel.indices(_SHELF14[:12])), :]
    bottom, top = _fourda_head(
        shoulder_r=x[..., skel.index("right_shoulder"), :],
        shoulder_l=x[..., skel.index("left_shoulder"), :],
        neck=x[..., 0, :],
        pelvis=x[..., 2, :],
        shoulder_centre=x[..., 0, :],
        head_centre=x[..., 1, :],
    )
    return _stack([*(out[..., k, :] for k in range(12)), bottom, top], x)


# --- output skeletons: the estimators' canonical15 poses in another joint set -----------------

# Per output skeleton, the target joints that a canonical15 point stands in for (a name) or
# that are the midpoint of two (a pair); the other joints are copied by name or are NaN.
# H36M's head: its Neck/Nose and Head lie between the shoulders and the crown; canonical15's
# only head point is the ear centre, so neck_nose is the midpoint of shoulder and ear centres
# (4D-Association's bottom head) and head is the ear centre, both on the shoulder-to-ear
# line, without the forward offset of H36M's points towards the face.
_OUTPUT_STAND_INS = {
    "coco17": {},
    "body25": {"neck": "shoulder_centre", "mid_hip": "hip_centre"},
    "panoptic15": {"neck": "shoulder_centre", "mid_hip": "hip_centre"},
    "h36m17": {
        "mid_hip": "hip_centre",
        "spine": ("hip_centre", "shoulder_centre"),
        "thorax": "shoulder_centre",
        "neck_nose": ("shoulder_centre", "head_centre"),
        "head": "head_centre",
    },
}
# What a note says beyond the rules above.
_OUTPUT_CAVEATS = {
    "h36m17": "neck_nose and head lie on the shoulder-to-ear line, without H36M's forward "
    "offset towards the face",
}


def _output_note(target: str, stand_ins) -> str:
    """The note of ``canonical15_to_<target>``: how each joint that is not copied is made."""
    made = [
        f"{joint} = {v if isinstance(v, str) else f'midpoint of {v[0]} and {v[1]}'}"
        for joint, v in stand_ins.items()
    ]
    missing = [j for j in get_skeleton(target).joints if j not in (*_CANONICAL15, *stand_ins)]
    if missing:
        made.append(f"NaN (canonical15 has no such point): {', '.join(missing)}")
    caveat = [_OUTPUT_CAVEATS[target]] if target in _OUTPUT_CAVEATS else []
    return "; ".join(["joints of the same name copied", *made, *caveat])


for _target, _stand_ins in _OUTPUT_STAND_INS.items():
    _register(
        f"canonical15_to_{_target}",
        "canonical15",
        _target,
        exact=False,  # each has stand-ins or NaN joints
        note=_output_note(_target, _stand_ins),
    )(_by_name_or_nan("canonical15", _target, _stand_ins))

# Output skeleton -> the mapping name from canonical15 (None: canonical15 itself). Shelf's
# mapping builds the top head in 3D, so it takes 3D poses only.
OUTPUT_SKELETONS = MappingProxyType(
    {
        "canonical15": None,
        "shelf14": "canonical15_to_shelf14_4da",
        **{target: f"canonical15_to_{target}" for target in _OUTPUT_STAND_INS},
    }
)


def output_mapping(skeleton: str) -> JointMapping | None:
    """The mapping of the estimators' ``canonical15`` poses ``[..., 15, C]`` to the output
    skeleton ``skeleton`` (:data:`OUTPUT_SKELETONS`), or None for ``canonical15`` itself;
    SkeletonError listing the known output skeletons for any other name."""
    try:
        name = OUTPUT_SKELETONS[skeleton]
    except KeyError:
        raise SkeletonError(
            f"unknown output skeleton {skeleton!r}; known: {', '.join(sorted(OUTPUT_SKELETONS))}"
        ) from None
    return None if name is None else get_mapping(name)
