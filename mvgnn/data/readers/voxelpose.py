"""VoxelPose (Tu et al., ECCV 2020) files for Shelf and Campus: calibration and 2D detections.

* ``calibration_{shelf,campus}.json``: ``{name: {"R": 3x3 world -> camera, "T": 3x1 camera
  CENTRE in world mm, "fx", "fy", "cx", "cy", "k": 3x1 radial (k1, k2, k3), "p": 2x1
  tangential (p1, p2)}}``, so ``x_cam = R (X - T)`` and ``t = -R T``. The file has no image
  size: pass it (Shelf 1032 x 776, Campus 360 x 288; :data:`KNOWN_IMAGE_SIZES`).
* ``pred_*_maskrcnn_hrnet_coco.pkl``: ``{"<camera>_<frame>": [{"pred": (17, 3)
  [x px, y px, score]}, ...]}`` of COCO-17 detections.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence

import numpy as np
import torch

from mvgnn.assets import SHIPPED_RIGS
from mvgnn.data.readers._common import load_json, make_camera, numeric_field, open_user_file
from mvgnn.data.readers._safe_pickle import safe_load
from mvgnn.data.readers.errors import ReaderError
from mvgnn.geometry import Rig

__all__ = ["KNOWN_IMAGE_SIZES", "read_voxelpose_calibration", "read_voxelpose_predictions"]

#: ``(width, height)`` in px of the datasets whose VoxelPose calibration we know.
KNOWN_IMAGE_SIZES: dict[str, tuple[int, int]] = {
    name: rig.image_size for name, rig in SHIPPED_RIGS.items()
}

COCO_JOINTS = 17
_KEY = re.compile(r"^(\d+)_(\d+)$")

ImageSize = Sequence[float] | Mapping[str, Sequence[float]] | str


def read_voxelpose_calibration(
    path: str | os.PathLike, image_size: ImageSize, *, dtype: torch.dtype = torch.float32
) -> Rig:
    """A :class:`~mvgnn.geometry.Rig` from a VoxelPose calibration JSON.

    Args:
        path: the JSON file.
        image_size: ``(width, height)`` px for every camera, or ``{camera name: (w, h)}``, or
            a dataset name of :data:`KNOWN_IMAGE_SIZES` (``"shelf"``, ``"campus"``).
        dtype: float dtype of the cameras.

    The camera centre ``T`` becomes ``t = -R T``; ``k`` and ``p`` become OpenCV's
    ``dist = (k1, k2, p1, p2, k3)`` (VoxelPose's projection uses the same model).
    """
    data = load_json(path, "calibration")
    if not isinstance(data, Mapping) or not data:
        raise ReaderError(f"{path}: expected a JSON object of cameras {{name: {{R, T, fx, ...}}}}")
    sizes = _image_sizes(image_size, list(data), path)
    cameras = []
    for name, entry in data.items():
        where = f"{path}: camera {name}"
        if not isinstance(entry, Mapping):
            raise ReaderError(f"{where}: expected an object with keys R, T, fx, fy, cx, cy, k, p")
        R = numeric_field(entry, "R", 9, where).reshape(3, 3)
        centre = numeric_field(entry, "T", 3, where)
        fx, fy, cx, cy = (
            float(numeric_field(entry, k, 1, where)[0]) for k in ("fx", "fy", "cx", "cy")
        )
        k = numeric_field(entry, "k", 3, where) if "k" in entry else np.zeros(3)
        p = numeric_field(entry, "p", 2, where) if "p" in entry else np.zeros(2)
        K = [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]
        dist = [k[0], k[1], p[0], p[1], k[2]]
        cameras.append(make_camera(K, R, -R @ centre, dist, sizes[name], str(name), where, dtype))
    return Rig(cameras, [str(n) for n in data])


def _image_sizes(image_size: ImageSize, names: list[str], path) -> dict[str, tuple[int, int]]:
    if isinstance(image_size, str):
        if image_size not in KNOWN_IMAGE_SIZES:
            raise ReaderError(
                f"{path}: unknown dataset {image_size!r} for the image size; known: "
                f"{sorted(KNOWN_IMAGE_SIZES)}, or pass (width, height)"
            )
        image_size = KNOWN_IMAGE_SIZES[image_size]
    if isinstance(image_size, Mapping):
        missing = [n for n in names if n not in image_size]
        if missing:
            raise ReaderError(f"{path}: no image size given for camera(s) {missing}")
        return {n: _size_pair(image_size[n], path) for n in names}
    pair = _size_pair(image_size, path)
    return dict.fromkeys(names, pair)


def _size_pair(value, path) -> tuple[int, int]:
    if value is None:
        raise ReaderError(
            f"{path}: a VoxelPose calibration has no image size; give it: "
            "rig_image_size=[W,H] (mvgnn-infer, mvgnn-bench), data.image_size=[W,H] (a data "
            f"group of mvgnn-train / mvgnn-eval), image_size=(w, h) or one of "
            f"{sorted(KNOWN_IMAGE_SIZES)} (read_rig in Python)"
        )
    try:
        w, h = (int(v) for v in value)
    except (TypeError, ValueError):
        raise ReaderError(f"{path}: image size {value!r} is not a (width, height) pair") from None
    if w <= 0 or h <= 0:
        raise ReaderError(f"{path}: image size {value!r} must be positive")
    return w, h


def read_voxelpose_predictions(path: str | os.PathLike) -> dict[tuple[int, int], np.ndarray]:
    """VoxelPose's 2D detection pickle as ``{(frame, camera): [P, 17, 3]}`` (x px, y px, score).

    Keys are sorted by frame, then camera; a key with no detection gives ``[0, 17, 3]``. The
    pickle is read with a restricted unpickler (numpy arrays and plain containers only), so a
    hostile file cannot run code.
    """
    try:
        with open_user_file(path, "pickle") as f:
            data = safe_load(f, str(path))
    except OSError as err:
        raise ReaderError(f"{path}: cannot be read ({err.strerror})") from None
    if not isinstance(data, Mapping):
        raise ReaderError(
            f"{path}: expected a dict {{'<camera>_<frame>': [...]}}, got {type(data).__name__}"
        )
    out: dict[tuple[int, int], np.ndarray] = {}
    for key, people in data.items():
        match = _KEY.match(str(key))
        if not match:
            raise ReaderError(f"{path}: key {key!r}: expected '<camera>_<frame>' (two integers)")
        camera, frame = int(match[1]), int(match[2])
        if not isinstance(people, Sequence):
            raise ReaderError(f"{path}: key {key!r}: expected a list of detections")
        poses = []
        for i, person in enumerate(people):
            where = f"{path}: key {key!r}, detection {i}"
            if not isinstance(person, Mapping) or "pred" not in person:
                raise ReaderError(f"{where}: expected a dict with key 'pred'")
            try:
                pred = np.asarray(person["pred"], dtype=np.float64)
            except (TypeError, ValueError):
                raise ReaderError(f"{where}: 'pred' is not numeric") from None
            if pred.shape != (COCO_JOINTS, 3):
                raise ReaderError(f"{where}: 'pred' has shape {pred.shape}, expected (17, 3)")
            if not np.isfinite(pred).all():
                raise ReaderError(f"{where}: 'pred' has a NaN or infinite value")
            poses.append(pred)
        out[(frame, camera)] = (
            np.stack(poses) if poses else np.zeros((0, COCO_JOINTS, 3), dtype=np.float64)
        )
    return dict(sorted(out.items()))
