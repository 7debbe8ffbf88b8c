"""Helpers shared by the readers: opening a user's file, JSON / YAML loading, numeric fields,
camera construction.

**Every file a reader opens goes through** :func:`open_user_file` (or :func:`read_user_bytes` /
:func:`read_user_text` / :func:`load_json` / :func:`load_yaml`, built on it), which makes a
user's file safe to open whatever it is:

* only a regular file is opened: a folder, a named pipe (FIFO), a device (``/dev/zero``) or a
  socket is refused by name from ``os.stat``, before anything opens it (a FIFO is never
  opened: that would wait for a writer forever); the file is then opened with
  ``O_NONBLOCK`` and checked again, so one swapped in meanwhile is refused too;
* its size is checked against the limit of its kind (:data:`FILE_LIMITS`) before it is
  read, and no more than the limit is ever read;
* JSON and YAML may nest at most :data:`MAX_NESTING` levels (a detections JSON nests 6, a
  poses file 7), so a 100,000-deep ``[[[...]]]`` is one :class:`ReaderError`, not a
  ``RecursionError``; a YAML file may hold at most :data:`MAX_YAML_NODES` nodes counting each
  ``*alias`` as a copy of what it names, so a "billion laughs" file is refused while it is
  parsed;
* pickles (:mod:`mvgnn.data.readers._safe_pickle`) may build at most
  :data:`MAX_PICKLE_OBJECTS` objects and :data:`MAX_PICKLE_BYTES` of array data, and expand
  (shared references counted at each use) to at most :data:`MAX_PICKLE_OBJECTS` objects.

The limits (``FILE_LIMITS[kind]``, in bytes; the readers look them up at each call, so a
program that needs more can raise one):

=================  ========  ================================================================
kind               limit     files
=================  ========  ================================================================
``calibration``    10 MB     rig YAML / JSON; VoxelPose, 4D-Association, Panoptic calibrations
                             (Panoptic's, 521 cameras: 0.25 MB)
``detections``     2 GB      the mvgnn detections JSON; one camera's MMPose video JSON
``frame``          50 MB     one frame's file: OpenPose ``*_keypoints.json``, MMPose image
                             JSON, Panoptic ``body3DScene_*.json``
``text``           1 GB      4D-Association ``detection/*.txt``, ``gt.txt``, ``skel.txt``
                             (Shelf's: 1 MB)
``mocap``          256 MB    CMU ASF / AMC (the longest CMU clip: ~10 MB)
``pickle``         500 MB    VoxelPose's detection pickle
``ground truth``   500 MB    ``actorsGT.mat`` / ``actorsGT.npy``
``poses``          2 GB      ``poses.json`` / ``predictions.json``
``noise model``    10 MB     a detection noise model YAML
``pose bank``      1 GB      a pose bank ``.npz`` (also its unpacked size)
=================  ========  ================================================================

The package's modules: :mod:`~mvgnn.data.readers._common.files` (the limits, opening and
reading a file, writing one atomically) and :mod:`~mvgnn.data.readers._common.parsing` (JSON,
YAML, ``.npy`` headers, calibration fields).
"""

from mvgnn.data.readers._common.files import (
    FILE_LIMITS,
    MAX_NESTING,
    MAX_PICKLE_BYTES,
    MAX_PICKLE_OBJECTS,
    MAX_YAML_NODES,
    open_user_file,
    read_user_bytes,
    read_user_text,
    refuse_special_file,
    size_text,
    write_text_atomically,
)
from mvgnn.data.readers._common.parsing import (
    check_json_depth,
    load_json,
    load_yaml,
    make_camera,
    numeric_field,
    read_npy_header,
)

__all__ = [
    "FILE_LIMITS",
    "MAX_NESTING",
    "MAX_PICKLE_BYTES",
    "MAX_PICKLE_OBJECTS",
    "MAX_YAML_NODES",
    "check_json_depth",
    "load_json",
    "load_yaml",
    "make_camera",
    "numeric_field",
    "open_user_file",
    "read_npy_header",
    "read_user_bytes",
    "read_user_text",
    "refuse_special_file",
    "size_text",
    "write_text_atomically",
]
