"""The named mappings between joint sets (:class:`JointMapping`, :data:`MAPPINGS`,
:func:`get_mapping`): reorderings by joint name, midpoints, the canonical15 constructions and
the head constructions of VoxelPose and 4D-Association, on numpy arrays or torch tensors
(whichever came in); :func:`mid_hip`, the pelvis root of any set."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from mvgnn.skeletons.joint_sets import _CANONICAL15, _SHELF14, Skeleton, SkeletonError, get_skeleton

__all__ = ["MAPPINGS", "JointMapping", "by_name", "coco2shelf3D", "get_mapping", "mid_hip"]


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
            source,
            skel.indices(shoulders),
            skel.indices(head),
            skel.indices(hips),
            _CANONICAL_LIMBS,
        )
    )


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
