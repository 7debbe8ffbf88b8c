"""The output skeletons: the estimators' ``canonical15`` poses in the joint set a user asks
for (:data:`OUTPUT_SKELETONS`, :func:`output_mapping`), each a registered mapping of
:mod:`mvgnn.skeletons.mappings` whose note says how every joint that is not copied is made."""

from __future__ import annotations

from types import MappingProxyType

from mvgnn.skeletons.joint_sets import _CANONICAL15, SkeletonError, get_skeleton
from mvgnn.skeletons.mappings import JointMapping, _by_name_or_nan, _register, get_mapping

__all__ = ["OUTPUT_SKELETONS", "output_mapping"]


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
