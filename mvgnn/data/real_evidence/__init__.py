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

The package's modules: :mod:`~mvgnn.data.real_evidence.common` (the joint sets, the evidence
assembly), :mod:`~mvgnn.data.real_evidence.people` (the centres made per 2D person),
:mod:`~mvgnn.data.real_evidence.openpose`, :mod:`~mvgnn.data.real_evidence.coco` and
:mod:`~mvgnn.data.real_evidence.top_down`.
"""

from mvgnn.data.real_evidence.coco import (
    COCO_HEAD_MODES,
    evidence_from_coco,
    evidence_from_voxelpose_predictions,
)
from mvgnn.data.real_evidence.common import (
    BODY25,
    CANONICAL,
    COCO17,
    HIP_CENTRE,
    body25_candidate_sources,
)
from mvgnn.data.real_evidence.openpose import evidence_from_openpose
from mvgnn.data.real_evidence.people import (
    CONSTRUCTED,
    LONE_EAR_WEIGHT,
    NECK_CENTRE_WEIGHT,
    OPENPOSE_HEAD_MODES,
    PeopleRule,
)
from mvgnn.data.real_evidence.top_down import evidence_from_people

__all__ = [
    "BODY25",
    "CANONICAL",
    "COCO17",
    "COCO_HEAD_MODES",
    "CONSTRUCTED",
    "HIP_CENTRE",
    "LONE_EAR_WEIGHT",
    "NECK_CENTRE_WEIGHT",
    "OPENPOSE_HEAD_MODES",
    "PeopleRule",
    "body25_candidate_sources",
    "evidence_from_coco",
    "evidence_from_openpose",
    "evidence_from_people",
    "evidence_from_voxelpose_predictions",
]
