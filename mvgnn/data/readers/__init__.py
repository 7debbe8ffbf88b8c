"""Readers of the real data formats, converting into mvgnn's conventions.

Every length comes out in **mm**, arrays are float64 numpy (cameras are
:class:`~mvgnn.geometry.Camera` / :class:`~mvgnn.geometry.Rig`: OpenCV pinhole, world ->
camera ``x_cam = R X + t``), joints as ``[J, 3]``. A malformed or truncated file raises
:class:`ReaderError` naming the file, the position (line / frame / camera / key) and what
was expected.

=============================  =============================================================
calibrations -> ``Rig``        :func:`read_rig` (detects the format),
                               :func:`read_voxelpose_calibration`,
                               :func:`read_4dassoc_calibration`,
                               :func:`read_panoptic_calibration`, :func:`read_rig_file`
                               (plain YAML/JSON schema), :func:`write_rig_yaml`,
                               :func:`load_shipped_rig` (``"shelf"``, ``"campus"``)
4D-Association (Shelf)         :func:`read_openpose_detections`,
                               :func:`read_4dassoc_detection_views`, :func:`read_skeletons`
Shelf / Campus ground truth    :func:`read_actors_gt` (``actorsGT.mat`` / ``.npy``)
VoxelPose 2D detections        :func:`read_voxelpose_predictions` (``pred_*.pkl``)
a user's 2D detections         :func:`open_detections` -> :class:`DetectionStream` of
                               :class:`DetectionFrame` (read frame by frame; mvgnn
                               detections JSON, OpenPose-format ``*_keypoints.json``
                               folders, MMPose prediction JSON),
                               :func:`read_detections` -> :class:`DetectionSequence`,
                               :func:`read_openpose_folder`, :func:`write_detections`
Panoptic 3D poses              :func:`read_panoptic_poses`
CMU mocap                      :func:`read_asf`, :func:`read_amc`
=============================  =============================================================
"""

from mvgnn.data.readers.actors_gt import read_actors_gt
from mvgnn.data.readers.cmu_mocap import (
    Y_UP_TO_Z_UP,
    AsfBone,
    AsfSkeleton,
    MotionClip,
    read_amc,
    read_asf,
)
from mvgnn.data.readers.detections import (
    DETECTION_SKELETONS,
    MAX_CLAMPED_SCORE,
    TOOL_MAX_SCORE,
    DetectionFrame,
    DetectionSequence,
    DetectionStream,
    open_detections,
    read_detections,
    read_openpose_folder,
    write_detections,
)
from mvgnn.data.readers.errors import ReaderError
from mvgnn.data.readers.four_d_association import (
    BODY25_PAF_PAIRS,
    OpenPoseFrame,
    read_4dassoc_calibration,
    read_4dassoc_detection_views,
    read_openpose_detections,
    read_skeletons,
    read_skeletons_with_confidence,
)
from mvgnn.data.readers.openpose_json import write_openpose_folder
from mvgnn.data.readers.panoptic import (
    PANOPTIC_HD_CAMERAS,
    PANOPTIC_TO_Z_UP,
    PanopticBodies,
    read_panoptic_calibration,
    read_panoptic_poses,
)
from mvgnn.data.readers.rig_files import (
    RIG_FORMATS,
    detect_rig_format,
    load_shipped_rig,
    read_rig,
    read_rig_file,
    read_rig_or_shipped,
    write_rig_yaml,
)
from mvgnn.data.readers.voxelpose import (
    KNOWN_IMAGE_SIZES,
    read_voxelpose_calibration,
    read_voxelpose_predictions,
)

__all__ = [
    "BODY25_PAF_PAIRS",
    "DETECTION_SKELETONS",
    "KNOWN_IMAGE_SIZES",
    "MAX_CLAMPED_SCORE",
    "PANOPTIC_HD_CAMERAS",
    "PANOPTIC_TO_Z_UP",
    "RIG_FORMATS",
    "TOOL_MAX_SCORE",
    "Y_UP_TO_Z_UP",
    "AsfBone",
    "AsfSkeleton",
    "DetectionFrame",
    "DetectionSequence",
    "DetectionStream",
    "MotionClip",
    "OpenPoseFrame",
    "PanopticBodies",
    "ReaderError",
    "detect_rig_format",
    "load_shipped_rig",
    "open_detections",
    "read_4dassoc_calibration",
    "read_4dassoc_detection_views",
    "read_actors_gt",
    "read_amc",
    "read_asf",
    "read_detections",
    "read_openpose_detections",
    "read_openpose_folder",
    "read_panoptic_calibration",
    "read_panoptic_poses",
    "read_rig",
    "read_rig_file",
    "read_rig_or_shipped",
    "read_skeletons",
    "read_skeletons_with_confidence",
    "read_voxelpose_calibration",
    "read_voxelpose_predictions",
    "write_detections",
    "write_openpose_folder",
    "write_rig_yaml",
]
