"""The user's formats: what ``mvgnn-infer`` writes (``poses.json``), and later the calibration
readers and writers and the exports (TRC, C3D, BVH, CSV). The dataset readers stay in
:mod:`mvgnn.data.readers`; the 2D tool outputs are read there too
(:func:`~mvgnn.data.readers.open_detections`).
"""

from mvgnn.io.poses import FORMAT, VERSION, PersonPoses, PosesFile, PosesWriter, read_poses

__all__ = ["FORMAT", "VERSION", "PersonPoses", "PosesFile", "PosesWriter", "read_poses"]
