"""The 3D picture of the capture space (:func:`plot_scene`): cameras, the capture box, the
estimated skeletons and the ground truth, z up, millimetres."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mvgnn.viz import common
from mvgnn.viz.common import PERSON_COLOURS, TRUTH_COLOUR, person_colour

__all__ = ["plot_scene"]


def _camera_table(cameras, camera_names, func: str):
    """Camera centres ``[V, 3]`` mm, optical axes ``[V, 3]`` (unit) and names ``[V]``."""
    if cameras is None:
        return np.zeros((0, 3)), np.zeros((0, 3)), []
    names = None
    if hasattr(cameras, "cameras") and hasattr(cameras, "names"):  # a Rig
        names, cameras = list(cameras.names), cameras.cameras
    if not (hasattr(cameras, "center") and hasattr(cameras, "R")):
        raise ValueError(
            f"{func}: cameras must be a mvgnn.geometry.Camera [V] or a Rig, got "
            f"{type(cameras).__name__}"
        )
    centres = common.checked_array(cameras.center, func, "cameras.center").reshape(-1, 3)
    rotations = common.checked_array(cameras.R, func, "cameras.R").reshape(-1, 3, 3)
    # The camera's +z (viewing) axis in world coordinates is R^T e_z: the third row of R.
    axes = rotations[:, 2, :]
    if camera_names is not None:
        names = [str(name) for name in camera_names]
        if len(names) != centres.shape[0]:
            raise ValueError(
                f"{func}: camera_names has {len(names)} names, expected one per camera "
                f"({centres.shape[0]})"
            )
    if names is None:
        names = [str(v) for v in range(centres.shape[0])]
    return centres, axes, names


def _box_corners(center: np.ndarray, size: np.ndarray) -> np.ndarray:
    """The 8 corners ``[8, 3]`` of an axis-aligned box, bit ``i`` of the index = axis ``i``."""
    signs = np.array([[(k >> i) & 1 for i in range(3)] for k in range(8)], dtype=np.float64)
    return center + (signs - 0.5) * size


def _box_edges(corners: np.ndarray) -> list[np.ndarray]:
    # Corners that differ in exactly one bit share an edge.
    return [corners[[a, a | 1 << i]] for a in range(8) for i in range(3) if not a >> i & 1]


def plot_scene(
    path,
    cameras,
    poses,
    joints: str = "canonical15",
    *,
    truth=None,
    truth_joints: str | None = None,
    scores=None,
    space_center=None,
    space_size=None,
    camera_names: Sequence[str] | None = None,
    title: str | None = None,
) -> Path:
    """A 3D picture of the capture space, written as PNG to ``path``.

    Args:
        path: the PNG file (parent folders are made).
        cameras: the rig, a :class:`~mvgnn.geometry.Camera` ``[V]`` (or a
            :class:`~mvgnn.geometry.Rig`, whose names label the cameras); drawn as a marker at
            each centre with a short line along its optical axis. ``None``: no cameras.
        poses: the estimates ``[P, J, 3]`` (mm, world; torch or numpy; ``P`` may be 0; NaN
            joints are skipped), person ``k`` in :func:`person_colour` ``(k)``.
        joints: the skeleton of ``poses`` (:func:`mvgnn.skeletons.get_skeleton`).
        truth: ground truth ``[Q, Jt, 3]`` (mm), drawn in black.
        truth_joints: the skeleton of ``truth`` (default ``joints``).
        scores: ``[P]`` a score per estimate, written above the person's highest joint.
        space_center, space_size: the capture box ``[3]`` (mm, centre and full extent),
            drawn as a wireframe; both or neither.
        camera_names: one label per camera (default the Rig's names, else ``0..V-1``).
        title: the figure title.

    Returns:
        ``path`` as a :class:`~pathlib.Path`. Raises ValueError for bad input, before
        anything is written.
    """
    func = "plot_scene"
    target = common.png_target(path, func)
    skeleton = common.checked_skeleton(joints, func, "joints")
    estimates = common.checked_poses(
        np.zeros((0, skeleton.num_joints, 3)) if poses is None else poses,
        skeleton.num_joints,
        func,
        "poses",
        joints,
    )
    truth_skeleton = common.checked_skeleton(
        joints if truth_joints is None else truth_joints, func, "truth_joints"
    )
    gt = None
    if truth is not None:
        gt = common.checked_poses(
            truth, truth_skeleton.num_joints, func, "truth", truth_skeleton.name
        )
    labels = None
    if scores is not None:
        labels = common.checked_array(scores, func, "scores").reshape(-1)
        if labels.shape != (estimates.shape[0],):
            raise ValueError(
                f"{func}: scores has {labels.size} values, expected one per pose "
                f"({estimates.shape[0]})"
            )
    if (space_center is None) != (space_size is None):
        raise ValueError(f"{func}: give both space_center and space_size (mm) or neither")
    box = None
    if space_center is not None:
        center = common.checked_vector3(space_center, func, "space_center")
        size = common.checked_vector3(space_size, func, "space_size")
        if (size <= 0).any():
            raise ValueError(f"{func}: space_size must be positive (mm), got {size.tolist()}")
        box = _box_corners(center, size)
    centres, axes, names = _camera_table(cameras, camera_names, func)

    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    figure = Figure(figsize=(8.0, 7.0), layout="constrained")
    ax = figure.add_subplot(projection="3d")
    extent_points = [centres, estimates.reshape(-1, 3)]
    if gt is not None:
        extent_points.append(gt.reshape(-1, 3))
    if box is not None:
        extent_points.append(box)
    known = np.concatenate(extent_points)
    known = known[np.isfinite(known).all(axis=1)]
    scale = float(np.ptp(known, axis=0).max()) if known.shape[0] > 1 else 0.0
    axis_length = max(0.08 * scale, 150.0)  # mm: visible, short against the scene

    if box is not None:
        ax.add_collection3d(
            Line3DCollection(_box_edges(box), colors="#999999", linewidths=0.8, linestyles="--")
        )
    if centres.shape[0]:
        tips = centres + axis_length * axes / np.linalg.norm(axes, axis=1, keepdims=True)
        ax.scatter(*centres.T, marker="^", s=40, color="#444444", depthshade=False)
        ax.add_collection3d(
            Line3DCollection(np.stack([centres, tips], axis=1), colors="#444444", linewidths=1.5)
        )
        for centre, name in zip(centres, names, strict=True):
            ax.text(*centre, f" {name}", fontsize=8, color="#444444")
        extent_points.append(tips)
    if gt is not None:
        for pose in gt:
            _draw_skeleton_3d(ax, pose, truth_skeleton.limbs, TRUTH_COLOUR, 1.2, Line3DCollection)
    for k, pose in enumerate(estimates):
        _draw_skeleton_3d(ax, pose, skeleton.limbs, person_colour(k), 2.5, Line3DCollection)
        finite = np.isfinite(pose).all(axis=1)
        if labels is not None and finite.any():
            label_at = pose[finite][np.argmax(pose[finite, 2])].copy()
            label_at[2] += 0.03 * max(scale, 1000.0)
            ax.text(*label_at, f"{labels[k]:.2f}", color=person_colour(k), fontsize=8, ha="center")

    _equal_aspect(ax, np.concatenate(extent_points))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.view_init(elev=25.0, azim=-60.0)
    handles = [
        Line2D([], [], color=person_colour(k), label=f"estimate {k}")
        for k in range(min(estimates.shape[0], len(PERSON_COLOURS)))
    ]
    if gt is not None and gt.shape[0]:
        handles.append(Line2D([], [], color=TRUTH_COLOUR, label="ground truth"))
    if handles:
        ax.legend(handles=handles, loc="upper left", fontsize=8)
    if title:
        figure.suptitle(title)
    return common.save_png(figure, target)


def _draw_skeleton_3d(ax, pose: np.ndarray, limbs, colour: str, width, collection_type) -> None:
    # Thick estimates, thin ground truth: mplot3d orders artists by depth, so the widths
    # (not the drawing order) keep both visible where they agree.
    finite = np.isfinite(pose).all(axis=1)
    if not finite.any():
        return
    ax.scatter(*pose[finite].T, s=3 * width, color=colour, depthshade=False)
    segments = common.limb_segments(pose, limbs)
    if segments:
        ax.add_collection3d(collection_type(segments, colors=colour, linewidths=width))


def _equal_aspect(ax, points: np.ndarray) -> None:
    """Limits around ``points [N, 3]`` (mm) with one mm the same length on every axis."""
    points = points[np.isfinite(points).all(axis=1)]
    if points.shape[0] == 0:
        points = np.array([[-1000.0, -1000.0, 0.0], [1000.0, 1000.0, 2000.0]])
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.maximum(hi - lo, 0.05 * max(float((hi - lo).max()), 1000.0))
    middle = (lo + hi) / 2
    lo, hi = middle - 0.525 * span, middle + 0.525 * span
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))
