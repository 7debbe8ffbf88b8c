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

from mvgnn.skeletons.joint_sets import SKELETONS, Skeleton, SkeletonError, get_skeleton
from mvgnn.skeletons.mappings import (
    MAPPINGS,
    JointMapping,
    by_name,
    coco2shelf3D,
    get_mapping,
    mid_hip,
)
from mvgnn.skeletons.outputs import OUTPUT_SKELETONS, output_mapping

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
