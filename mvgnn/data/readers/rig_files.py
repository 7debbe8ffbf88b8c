"""Rig files: the plain mvgnn schema (YAML/JSON), format detection, writing, shipped rigs.

The plain schema is :meth:`mvgnn.geometry.Rig.from_dict`'s (millimetres, OpenCV, world ->
camera)::

    cameras:
      - name: cam0
        image_size: [1920, 1080]
        K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
        dist: [k1, k2, p1, p2, k3]
        R: [[...], [...], [...]]
        t: [tx, ty, tz]          # or center: [cx, cy, cz]

:func:`read_rig` also recognises the VoxelPose, 4D-Association and Panoptic calibrations.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import torch

from mvgnn.assets import SHIPPED_RIGS, rig_path
from mvgnn.data.readers._common import load_json, load_yaml, write_text_atomically
from mvgnn.data.readers.errors import ReaderError
from mvgnn.data.readers.four_d_association import read_4dassoc_calibration
from mvgnn.data.readers.panoptic import PANOPTIC_HD_CAMERAS, read_panoptic_calibration
from mvgnn.data.readers.voxelpose import ImageSize, read_voxelpose_calibration
from mvgnn.geometry import CameraError, Rig

__all__ = [
    "RIG_FORMATS",
    "detect_rig_format",
    "load_shipped_rig",
    "read_rig",
    "read_rig_file",
    "read_rig_or_shipped",
    "write_rig_yaml",
]

RIG_FORMATS = ("mvgnn", "voxelpose", "4d_association", "panoptic")
_YAML_SUFFIXES = (".yaml", ".yml")


def _load(path) -> object:
    if Path(path).suffix.lower() in _YAML_SUFFIXES:
        return load_yaml(path, "calibration")
    return load_json(path, "calibration")


def read_rig_file(path: str | os.PathLike, *, dtype: torch.dtype = torch.float32) -> Rig:
    """A rig in the plain mvgnn schema (YAML or JSON; see the module docstring)."""
    try:
        return Rig.from_dict(_load(path), source=str(path), dtype=dtype)
    except CameraError as err:
        raise ReaderError(str(err)) from None


def detect_rig_format(path: str | os.PathLike) -> str:
    """Which of :data:`RIG_FORMATS` the file is (by its keys, not its name)."""
    if Path(path).suffix.lower() in _YAML_SUFFIXES:
        return "mvgnn"
    return _format_of(load_json(path, "calibration"), path)


def _format_of(data, path) -> str:
    if isinstance(data, Mapping) and "cameras" in data:
        cams = data["cameras"]
        if isinstance(cams, list) and cams and isinstance(cams[0], Mapping):
            if "distCoef" in cams[0] or "resolution" in cams[0]:
                return "panoptic"
        return "mvgnn"
    if isinstance(data, Mapping) and data:
        first = next(iter(data.values()))
        if isinstance(first, Mapping):
            if "RT" in first:
                return "4d_association"
            if "T" in first and "fx" in first:
                return "voxelpose"
    raise ReaderError(
        f"{path}: not a known rig format: expected the mvgnn schema ({{'cameras': ...}}), a "
        f"Panoptic calibration ({{'cameras': [{{'distCoef', ...}}]}}), a 4D-Association "
        f"({{name: {{'K', 'RT', 'imgSize'}}}}) or a VoxelPose "
        f"({{name: {{'R', 'T', 'fx', ...}}}}) one"
    )


def read_rig(
    path: str | os.PathLike,
    *,
    image_size: ImageSize | None = None,
    cameras: Sequence[str] | None = None,
    z_up: bool = False,
    dtype: torch.dtype = torch.float32,
) -> Rig:
    """Read a calibration in any of :data:`RIG_FORMATS`, detected from its content.

    Args:
        image_size: VoxelPose files only (they do not store it): ``(w, h)``, a per-camera
            mapping or a dataset name (``"shelf"``, ``"campus"``).
        cameras: Panoptic files only: the camera names to keep (default the 5 standard HD).
        z_up: Panoptic files only: remap the y-down world to z-up.
        dtype: float dtype of the cameras.
    """
    fmt = detect_rig_format(path)
    if fmt != "voxelpose" and image_size is not None:
        raise ReaderError(
            f"{path}: image_size= is for VoxelPose files; this is {fmt} (it has its own)"
        )
    if fmt != "panoptic" and (cameras is not None or z_up):
        raise ReaderError(f"{path}: cameras= and z_up= are for Panoptic files; this is {fmt}")
    if fmt == "voxelpose":
        return read_voxelpose_calibration(path, image_size, dtype=dtype)
    if fmt == "4d_association":
        return read_4dassoc_calibration(path, dtype=dtype)
    if fmt == "panoptic":
        chosen = PANOPTIC_HD_CAMERAS if cameras is None else cameras
        return read_panoptic_calibration(path, chosen, z_up=z_up, dtype=dtype)
    return read_rig_file(path, dtype=dtype)


def write_rig_yaml(rig: Rig, path: str | os.PathLike) -> Path:
    """Write ``rig`` in the plain schema; :func:`read_rig_file` reads it back exactly.

    Values are written as the shortest decimals that give back the cameras' dtype exactly
    (float32 cameras: ``1063.5121``, not ``1063.5120849609375``). A rig that could not be
    read back (a camera built unchecked with a NaN, a non-rotation ``R`` or no image size)
    raises ``ValueError`` naming the camera and writes nothing; the file is replaced
    atomically, so a failed write leaves the old file as it was.
    """
    import numpy as np
    import yaml

    if not isinstance(rig, Rig):
        raise ValueError(f"write_rig_yaml: rig is a {type(rig).__name__}, expected a Rig")

    def shortest(value):
        if isinstance(value, list):
            return [shortest(v) for v in value]
        if isinstance(value, float) and rig.cameras.dtype == torch.float32:
            return float(str(np.float32(value)))
        return value

    data = {
        "cameras": [
            {key: shortest(value) for key, value in camera.items()}
            for camera in rig.to_dict()["cameras"]
        ]
    }
    try:
        Rig.from_dict(data, source=f"write_rig_yaml({path})", dtype=rig.cameras.dtype)
    except CameraError as err:
        raise ValueError(f"{err}; nothing written") from None
    header = (
        "# mvgnn rig: OpenCV pinhole, world -> camera x_cam = R X + t, millimetres;\n"
        "# K in px, dist = (k1, k2, p1, p2, k3), image_size = (width, height) px.\n"
    )
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    return write_text_atomically(path, header + text)


def load_shipped_rig(name: str, *, dtype: torch.dtype = torch.float32) -> Rig:
    """A rig shipped in :mod:`mvgnn.assets` (``"shelf"``, ``"campus"``), image sizes known."""
    if name not in SHIPPED_RIGS:
        raise KeyError(f"no shipped rig {name!r}; shipped: {sorted(SHIPPED_RIGS)}")
    info = SHIPPED_RIGS[name]
    path = rig_path(name)
    if info.format == "voxelpose":
        return read_voxelpose_calibration(path, info.image_size, dtype=dtype)
    return read_rig(path, dtype=dtype)


def read_rig_or_shipped(
    value: str | os.PathLike,
    *,
    image_size: ImageSize | None = None,
    cameras: Sequence[str | int] | None = None,
    z_up: bool = False,
    root: str | os.PathLike | None = None,
    under_data_root: bool = False,
    dtype: torch.dtype = torch.float32,
) -> Rig:
    """A shipped rig by name (``"shelf"``, ``"campus"``), else the calibration file at
    ``value`` (:func:`read_rig`): the one way a rig is opened, by the user's door and by the
    dataset configs.

    Where the file is: an absolute path, else a path relative to the working directory; with
    ``under_data_root`` (the dataset configs), one that is not there is looked for under the
    data root (``root``, else ``$MVGNN_DATA``: :func:`mvgnn.paths.require_data`).

    Args:
        image_size: VoxelPose files only (they do not store it): ``(w, h)`` px, a
            per-camera mapping or a dataset name.
        cameras: the views to keep, in order (names or indices); for a Panoptic file, the
            camera names to read (default its 5 standard HD cameras).
        z_up: Panoptic files only: remap its y-down world to z-up.
    """
    keys = None if cameras is None else [c if isinstance(c, int) else str(c) for c in cameras]
    if str(value) in SHIPPED_RIGS:
        if image_size is not None or z_up:
            raise ReaderError(
                f"rig {str(value)!r} is shipped with its image sizes and z up; drop "
                "image_size / z_up"
            )
        rig = load_shipped_rig(str(value), dtype=dtype)
        return rig if keys is None else rig.subset(keys)
    path = Path(value).expanduser()
    if under_data_root and not path.is_absolute() and not path.exists():
        from mvgnn.paths import require_data

        what = f"rig {str(value)!r} (not a shipped name: {sorted(SHIPPED_RIGS)})"
        path = require_data(path, root, what=what)
    elif not path.exists() and not path.suffix:
        raise ReaderError(
            f"{value}: neither a shipped rig ({', '.join(sorted(SHIPPED_RIGS))}) nor a "
            "calibration file"
        )
    if detect_rig_format(path) == "panoptic":
        names = None if keys is None else [str(k) for k in keys]
        return read_rig(path, image_size=image_size, cameras=names, z_up=z_up, dtype=dtype)
    rig = read_rig(path, image_size=image_size, z_up=z_up, dtype=dtype)
    return rig if keys is None else rig.subset(keys)
