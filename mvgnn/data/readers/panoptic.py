"""CMU Panoptic Studio (Joo et al.) files: session calibration and 3D body poses.

* ``calibration_<session>.json``: ``{"cameras": [{"name", "type", "resolution": [w, h], "K":
  3x3, "distCoef": 5 (OpenCV order), "R": 3x3, "t": 3x1 (cm)}, ...]}``, world -> camera.
* ``hdPose3d_stage1_coco19/body3DScene_<frame>.json``: ``{"bodies": [{"id", "joints19": 19 x
  [x, y, z, confidence] flattened, cm}], "univTime", ...}``; a joint the system missed has
  confidence -1.

The Panoptic world is y-down (gravity along +y). ``z_up=True`` maps it to the z-up world
VoxelPose and most multi-view work use: ``X_new = PANOPTIC_TO_Z_UP @ X_old``, i.e.
``(x, y, z) -> (x, z, -y)``; cameras follow as ``R_new = R @ PANOPTIC_TO_Z_UP.T``. This is
VoxelPose's ``M = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]`` as it uses it, on row vectors
(``X_old @ M``), so ``PANOPTIC_TO_Z_UP = M.T``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from mvgnn.data.readers._common import load_json, make_camera, numeric_field
from mvgnn.data.readers.errors import ReaderError
from mvgnn.geometry import Rig

__all__ = [
    "PANOPTIC_HD_CAMERAS",
    "PANOPTIC_TO_Z_UP",
    "PanopticBodies",
    "read_panoptic_calibration",
    "read_panoptic_poses",
]

CM_TO_MM = 10.0
JOINTS19 = 19

#: Rotation y-down Panoptic world -> z-up world, on column vectors: ``X_new = A @ X_old``.
PANOPTIC_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

#: The standard 5 HD cameras of Panoptic multi-person work (VoxelPose and followers).
PANOPTIC_HD_CAMERAS: tuple[str, ...] = ("00_03", "00_06", "00_12", "00_13", "00_23")


def read_panoptic_calibration(
    path: str | os.PathLike,
    cameras: Sequence[str] | None = PANOPTIC_HD_CAMERAS,
    *,
    z_up: bool = False,
    dtype: torch.dtype = torch.float32,
) -> Rig:
    """A :class:`~mvgnn.geometry.Rig` of the chosen cameras of a Panoptic calibration.

    Args:
        path: ``calibration_<session>.json``.
        cameras: camera names in the wanted view order (default: the 5 standard HD ones);
            ``None`` takes every camera of the file, in its order.
        z_up: remap the world to z-up (see the module docstring).
        dtype: float dtype of the cameras.

    ``t`` is converted from cm to mm; ``image_size`` is the camera's ``resolution``.
    """
    data = load_json(path, "calibration")
    if not isinstance(data, Mapping) or not isinstance(data.get("cameras"), list):
        raise ReaderError(f"{path}: expected a JSON object with a list 'cameras'")
    entries = {}
    for i, entry in enumerate(data["cameras"]):
        if not isinstance(entry, Mapping) or "name" not in entry:
            raise ReaderError(f"{path}: cameras[{i}]: expected an object with a 'name'")
        entries[str(entry["name"])] = entry
    names = list(entries) if cameras is None else [str(c) for c in cameras]
    missing = [n for n in names if n not in entries]
    if missing:
        hd = [n for n, e in entries.items() if e.get("type") == "hd"]
        raise ReaderError(f"{path}: no camera(s) {missing} in the file (its HD cameras: {hd})")
    chosen = []
    for name in names:
        entry, where = entries[name], f"{path}: camera {name}"
        K = numeric_field(entry, "K", 9, where).reshape(3, 3)
        R = numeric_field(entry, "R", 9, where).reshape(3, 3)
        t = numeric_field(entry, "t", 3, where) * CM_TO_MM
        dist = numeric_field(entry, "distCoef", 5, where)
        size = numeric_field(entry, "resolution", 2, where)
        if z_up:
            R = R @ PANOPTIC_TO_Z_UP.T
        chosen.append(make_camera(K, R, t, dist, size, name, where, dtype))
    return Rig(chosen, names)


@dataclass(frozen=True)
class PanopticBodies:
    """The 3D bodies of one Panoptic frame (coco19 joints).

    Attributes:
        ids: ``[P]`` int64 body ids (stable across frames).
        joints: ``[P, 19, 3]`` float64, mm (world; z-up if read with ``z_up=True``).
        confidence: ``[P, 19]`` float64, -1 where the joint was not reconstructed.
        univ_time: the frame's ``univTime`` (ms), NaN if absent.
    """

    ids: np.ndarray
    joints: np.ndarray
    confidence: np.ndarray
    univ_time: float


def read_panoptic_poses(path: str | os.PathLike, *, z_up: bool = False) -> PanopticBodies:
    """The bodies of a ``body3DScene_<frame>.json`` file, in mm."""
    data = load_json(path, "frame")
    if not isinstance(data, Mapping) or not isinstance(data.get("bodies"), list):
        raise ReaderError(f"{path}: expected a JSON object with a list 'bodies'")
    ids, joints, conf = [], [], []
    for i, body in enumerate(data["bodies"]):
        where = f"{path}: bodies[{i}]"
        if not isinstance(body, Mapping) or "id" not in body:
            raise ReaderError(f"{where}: expected an object with keys 'id' and 'joints19'")
        values = numeric_field(body, "joints19", 4 * JOINTS19, where).reshape(JOINTS19, 4)
        ids.append(int(body["id"]))
        joints.append(values[:, :3] * CM_TO_MM)
        conf.append(values[:, 3])
    if len(set(ids)) != len(ids):
        raise ReaderError(f"{path}: body ids {ids} repeat, expected unique ids")
    joints = np.stack(joints) if joints else np.zeros((0, JOINTS19, 3))
    if z_up:
        joints = joints @ PANOPTIC_TO_Z_UP.T
    return PanopticBodies(
        ids=np.asarray(ids, dtype=np.int64),
        joints=joints,
        confidence=np.stack(conf) if conf else np.zeros((0, JOINTS19)),
        univ_time=float(data.get("univTime", float("nan"))),
    )
