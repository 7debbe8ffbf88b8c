"""What every 2D-detections format shares: the frame-by-frame stream and its checks.

:class:`DetectionStream` is what :func:`mvgnn.data.readers.open_detections` returns for every
format: an index of (camera, frame number) -> where that view's people are, built up front,
and a loader that reads one entry when its frame is reached. People are ``[P, J, 3]`` float64
rows (x px, y px, score): pixels in that camera's image (x right, y down), score in [0, 1]
with 0 = "not detected".

A fault of one file (or of one view of one frame) is a :class:`FrameProblem`: the stream
drops that view for that frame and records the message; any other :class:`ReaderError`
(a fault of the whole input) stops it.

The package's modules: :mod:`~mvgnn.data.readers._detection_stream.stream` (the stream and
its records), :mod:`~mvgnn.data.readers._detection_stream.files` (folders, files and frame
numbers) and :mod:`~mvgnn.data.readers._detection_stream.parsing` (skeletons, values, the
stream of a folder of per-frame files).
"""

from mvgnn.data.readers._detection_stream.files import (
    MAX_FRAME_NUMBER,
    check_frame_number,
    files_ending,
    format_numbers,
    has_file_ending,
    natural_key,
    number_files,
    select_views,
    sub_folders,
)
from mvgnn.data.readers._detection_stream.parsing import (
    SNIFF_FILES,
    SkeletonChoice,
    camera_files_stream,
    check_max_score,
    check_skeleton_argument,
    checked_joints,
    is_number,
    numeric,
    preparsed,
    short,
    sniff_skeleton,
    stack_people,
)
from mvgnn.data.readers._detection_stream.stream import (
    DETECTION_SKELETONS,
    MAX_CLAMPED_SCORE,
    TOOL_MAX_SCORE,
    DetectionFrame,
    DetectionStream,
    FrameProblem,
    ViewData,
)

__all__ = [
    "DETECTION_SKELETONS",
    "MAX_CLAMPED_SCORE",
    "MAX_FRAME_NUMBER",
    "SNIFF_FILES",
    "TOOL_MAX_SCORE",
    "DetectionFrame",
    "DetectionStream",
    "FrameProblem",
    "SkeletonChoice",
    "ViewData",
    "camera_files_stream",
    "check_frame_number",
    "check_max_score",
    "check_skeleton_argument",
    "checked_joints",
    "files_ending",
    "format_numbers",
    "has_file_ending",
    "is_number",
    "natural_key",
    "number_files",
    "numeric",
    "preparsed",
    "select_views",
    "short",
    "sniff_skeleton",
    "stack_people",
    "sub_folders",
]
