"""4D-Association (Zhang et al., CVPR 2020) files: calibration, OpenPose detections, skeletons.

Formats, as the reference C++ code reads them (whitespace-separated numbers; line breaks
carry no meaning):

* ``calibration.json``: ``{name: {"K": 9 row-major, "RT": 12 row-major 3x4 world -> camera
  in metres, "imgSize": [w, h], "distCoeff": optional}}``.
* ``detection/{view}.txt``: header ``skel_type frame_count`` (type 4 = BODY_25); per frame,
  for each of the 25 joints its candidate count ``n`` then a ``3 x n`` matrix, row-major (rows
  ``x / (W - 1)``, ``y / (H - 1)``, score); then, for each of the 26 PAF limbs of
  :data:`BODY25_PAF_PAIRS`, an ``n_a x n_b`` row-major matrix of PAF scores between the
  candidates of its two joints.
* ``gt.txt`` / ``skel.txt``: header ``joint_count frame_count``; per frame a person count, then
  per person its id and a ``4 x J`` row-major matrix (rows x, y, z in metres, then 1 for the
  ground truth or a per-joint confidence for 4D-Association's own output).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

from mvgnn.data.readers._common import load_json, make_camera, numeric_field
from mvgnn.data.readers._tokens import NumberStream
from mvgnn.data.readers.errors import ReaderError
from mvgnn.geometry import Rig

__all__ = [
    "BODY25_PAF_PAIRS",
    "OpenPoseFrame",
    "read_4dassoc_calibration",
    "read_4dassoc_detection_views",
    "read_openpose_detections",
    "read_skeletons",
    "read_skeletons_with_confidence",
]

M_TO_MM = 1000.0
SKEL_TYPE_BODY25 = 4
BODY25_JOINTS = 25

#: The 26 BODY_25 PAF limbs in the order the detection files store them, as
#: ``(joint_a, joint_b)``; limb ``i``'s matrix is ``[n_a, n_b]``.
BODY25_PAF_PAIRS: tuple[tuple[int, int], ...] = (
    (1, 8), (9, 10), (10, 11), (8, 9), (8, 12), (12, 13), (13, 14), (1, 2), (2, 3),
    (3, 4), (2, 17), (1, 5), (5, 6), (6, 7), (5, 18), (1, 0), (0, 15), (0, 16),
    (15, 17), (16, 18), (14, 19), (19, 20), (14, 21), (11, 22), (22, 23), (11, 24),
)  # fmt: skip


# --- calibration --------------------------------------------------------------------------
def read_4dassoc_calibration(path: str | os.PathLike, *, dtype: torch.dtype = torch.float32) -> Rig:
    """A :class:`~mvgnn.geometry.Rig` from a 4D-Association ``calibration.json``.

    ``RT`` is world -> camera in metres; ``t`` is converted to mm. The cameras keep the
    file's order and names. ``distCoeff`` (OpenCV order, optional) defaults to zeros.
    """
    data = load_json(path, "calibration")
    if not isinstance(data, Mapping) or not data:
        raise ReaderError(f"{path}: expected a JSON object of cameras {{name: {{K, RT, ...}}}}")
    cameras, names = [], []
    for name, entry in data.items():
        where = f"{path}: camera {name!r}"
        if not isinstance(entry, Mapping):
            raise ReaderError(f"{where}: expected an object with keys K, RT, imgSize")
        K = numeric_field(entry, "K", 9, where).reshape(3, 3)
        RT = numeric_field(entry, "RT", 12, where).reshape(3, 4)
        size = numeric_field(entry, "imgSize", 2, where)
        dist = np.zeros(5)
        if "distCoeff" in entry:
            coeffs = numeric_field(entry, "distCoeff", None, where)
            if coeffs.size > 5:
                raise ReaderError(
                    f"{where}: key 'distCoeff' has {coeffs.size} values, expected <= 5"
                )
            dist[: coeffs.size] = coeffs
        cameras.append(
            make_camera(K, RT[:, :3], RT[:, 3] * M_TO_MM, dist, size, str(name), where, dtype)
        )
        names.append(str(name))
    return Rig(cameras, names)


# --- detections ---------------------------------------------------------------------------
@dataclass(frozen=True)
class OpenPoseFrame:
    """The OpenPose BODY_25 evidence of one view in one frame.

    Attributes:
        joints: 25 arrays ``[n_j, 3]``: the candidates of joint ``j`` as (x px, y px, score).
        pafs: 26 arrays ``[n_a, n_b]``: PAF scores between the candidates of the two joints of
            limb ``i`` = :data:`BODY25_PAF_PAIRS` ``[i]`` (raw values; 4D-Association's own code
            raises them to the power 0.2 before use).
    """

    joints: list[np.ndarray]
    pafs: list[np.ndarray]
    paf_pairs: ClassVar[tuple[tuple[int, int], ...]] = BODY25_PAF_PAIRS


def read_openpose_detections(
    path: str | os.PathLike, image_size: Sequence[float]
) -> list[OpenPoseFrame]:
    """The frames of one view's 4D-Association detection file.

    Args:
        path: a ``detection/{view}.txt`` file.
        image_size: the view's ``(width, height)`` in px; the file stores ``x / (W - 1)`` and
            ``y / (H - 1)``.

    Returns one :class:`OpenPoseFrame` per frame. Raises :class:`ReaderError` naming the frame
    and joint (or limb) of a truncated or malformed file.
    """
    width, height = (float(v) for v in image_size)
    scale = np.array([[width - 1.0, height - 1.0, 1.0]])
    stream = NumberStream(path)
    skel_type = stream.take_count("header: skeleton type")
    if skel_type != SKEL_TYPE_BODY25:
        raise ReaderError(
            f"{path}: line 1: skeleton type {skel_type}, expected {SKEL_TYPE_BODY25} (BODY_25)"
        )
    n_frames = stream.take_count("header: frame count")
    frames = []
    for f in range(n_frames):
        joints = []
        for j in range(BODY25_JOINTS):
            n = stream.take_count(f"frame {f}, joint {j}: candidate count", maximum=10_000)
            block = stream.take(3 * n, f"frame {f}, joint {j}: 3 x {n} candidate matrix")
            joints.append(block.reshape(3, n).T * scale)
        pafs = []
        for i, (a, b) in enumerate(BODY25_PAF_PAIRS):
            na, nb = len(joints[a]), len(joints[b])
            block = stream.take(na * nb, f"frame {f}, PAF {i} (joints {a}-{b}): {na} x {nb} matrix")
            pafs.append(block.reshape(na, nb).copy())
        frames.append(OpenPoseFrame(joints, pafs))
    stream.expect_end(f"the {n_frames} frames of the header")
    return frames


def read_4dassoc_detection_views(folder: str | os.PathLike, rig: Rig) -> list[list[OpenPoseFrame]]:
    """``{folder}/{name}.txt`` for every camera of ``rig``, in rig order: ``[V][F]`` frames.

    Each view uses its camera's image size; all views must hold the same number of frames.
    """
    folder = Path(folder)
    views = [
        read_openpose_detections(folder / f"{name}.txt", camera.image_size.tolist())
        for name, camera in zip(rig.names, rig, strict=True)
    ]
    counts = {name: len(v) for name, v in zip(rig.names, views, strict=True)}
    if len(set(counts.values())) > 1:
        raise ReaderError(f"{folder}: the views hold different frame counts: {counts}")
    return views


# --- 3D skeletons -------------------------------------------------------------------------
def read_skeletons_with_confidence(
    path: str | os.PathLike,
) -> list[dict[int, tuple[np.ndarray, np.ndarray]]]:
    """Like :func:`read_skeletons`, with the 4th row: person id -> (``[J, 3]`` mm, ``[J]``).

    In ``gt.txt`` the 4th row is all 1; in 4D-Association's ``skel.txt`` it is a per-joint
    confidence, 0 for joints it did not reconstruct (stored as (0, 0, 0)).
    """
    stream = NumberStream(path)
    n_joints = stream.take_count("header: joint count", maximum=10_000)
    n_frames = stream.take_count("header: frame count")
    if n_joints == 0:
        raise ReaderError(f"{path}: line 1: joint count 0, expected at least 1")
    frames = []
    for f in range(n_frames):
        people = {}
        n_people = stream.take_count(f"frame {f}: person count", maximum=10_000)
        for p in range(n_people):
            start = stream.pos
            pid = stream.take_count(f"frame {f}, person {p}: id")
            if pid in people:
                raise ReaderError(
                    f"{path}: line {stream.line_of(start)}: frame {f}, person {p}: id {pid} "
                    f"repeats in the frame, expected unique ids"
                )
            block = stream.take(
                4 * n_joints, f"frame {f}, person {p} (id {pid}): 4 x {n_joints} matrix"
            ).reshape(4, n_joints)
            people[pid] = (block[:3].T * M_TO_MM, block[3].copy())
        frames.append(people)
    stream.expect_end(f"the {n_frames} frames of the header")
    return frames


def read_skeletons(path: str | os.PathLike) -> list[dict[int, np.ndarray]]:
    """3D skeletons of a 4D-Association ``gt.txt`` / ``skel.txt``.

    Returns one dict per frame: person id -> joints ``[J, 3]`` float64 in mm (world frame of
    the calibration). Joints are kept as stored (see :func:`read_skeletons_with_confidence`
    for the per-joint confidence of ``skel.txt``).
    """
    return [
        {pid: joints for pid, (joints, _) in frame.items()}
        for frame in read_skeletons_with_confidence(path)
    ]
