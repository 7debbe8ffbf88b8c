"""PNG pictures of a frame, its estimates and a training run.

* :func:`plot_scene`: the capture space in 3D (cameras, capture box, estimated skeletons and
  the ground truth), z up, millimetres;
* :func:`plot_views`: one panel per camera image: the 2D evidence (candidates or heatmaps)
  with the estimated and true skeletons reprojected into it, pixels;
* :func:`plot_training_curves`: the metrics of a Lightning ``CSVLogger`` run against the
  training step.

Person ``k`` has colour :func:`person_colour` ``(k)`` in every picture; the ground truth is
black. The figures are made with :class:`matplotlib.figure.Figure` on the Agg canvas (no
pyplot: no global figure state, no GUI backend, safe in threads), and matplotlib is imported
inside the functions so that importing this module (the CLI does) stays cheap. Each PNG is
written to a temporary file beside the target and moved onto it, so a failure never leaves a
half-written picture; every input is checked before anything is drawn or written.
"""

from __future__ import annotations

import csv
import math
import os
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mvgnn.skeletons import SkeletonError, get_skeleton

__all__ = [
    "EVIDENCE_MODES",
    "PERSON_COLOURS",
    "TRUTH_COLOUR",
    "person_colour",
    "plot_found",
    "plot_scene",
    "plot_training_curves",
    "plot_views",
]

#: matplotlib's qualitative ``tab10`` colours, written out so that no matplotlib import is
#: needed to name them; person ``k`` gets ``PERSON_COLOURS[k % 10]``.
PERSON_COLOURS: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)  # fmt: skip
TRUTH_COLOUR = "#000000"

_DPI = 100
_CANDIDATE_CMAP = "viridis"
# Metric-name prefixes that name the stage a metric was logged in, and the suffixes Lightning
# appends when a metric is logged both per step and per epoch: a family is what remains.
_STAGES = ("train", "val", "test", "predict")
_LIGHTNING_SUFFIXES = ("_step", "_epoch")


def person_colour(k: int) -> str:
    """The colour of person ``k`` (hex), the same in :func:`plot_scene` and :func:`plot_views`."""
    return PERSON_COLOURS[int(k) % len(PERSON_COLOURS)]


# --- input checks ------------------------------------------------------------------------------
def _skeleton(name, func: str, argument: str):
    try:
        return get_skeleton(name)
    except SkeletonError as err:
        raise ValueError(f"{func}: {argument} {name!r} is not a skeleton ({err})") from None


def _as_array(value, func: str, argument: str) -> np.ndarray:
    """A float64 numpy copy of a torch tensor, numpy array or nested sequence."""
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    try:
        return np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{func}: {argument} is not numeric ({err})") from None


def _poses(value, num_joints: int, func: str, argument: str, joints: str) -> np.ndarray:
    """``[P, J, 3]`` float64 (``P`` may be 0) with ``J`` the skeleton's joint count."""
    poses = _as_array(value, func, argument)
    if poses.ndim != 3 or poses.shape[-1] != 3:
        raise ValueError(
            f"{func}: {argument} has shape {poses.shape}, expected [P, {num_joints}, 3] (mm)"
        )
    if poses.shape[0] and poses.shape[1] != num_joints:
        raise ValueError(
            f"{func}: {argument} has {poses.shape[1]} joints, expected the {num_joints} of "
            f"{joints!r}: shape [P, {num_joints}, 3]"
        )
    return poses


def _vector3(value, func: str, argument: str) -> np.ndarray:
    vector = _as_array(value, func, argument)
    if vector.shape != (3,) or not np.isfinite(vector).all():
        raise ValueError(f"{func}: {argument} must be 3 finite numbers (mm), got {vector.tolist()}")
    return vector


# --- writing -----------------------------------------------------------------------------------
def _save(figure, path: Path) -> Path:
    """Render ``figure`` to PNG at ``path`` atomically (temporary file + ``os.replace``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(figure)
    path.parent.mkdir(parents=True, exist_ok=True)
    # A unique name beside the target: os.replace is atomic within one file system, and
    # opening it "x" (unlike mkstemp's 0600) gives the PNG the user's usual permissions.
    temporary = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        with open(temporary, "xb") as handle:
            figure.savefig(handle, format="png", dpi=_DPI)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return path


def _target(path, func: str) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"{func}: path must be a file path, got {type(path).__name__}")
    target = Path(path)
    if target.is_dir():
        raise ValueError(f"{func}: path {str(target)!r} is a folder, expected a .png file path")
    return target


# --- 3D scene ----------------------------------------------------------------------------------
def _limb_segments(pose: np.ndarray, limbs) -> list[np.ndarray]:
    """The ``[2, D]`` segments of the limbs whose two joints are both finite."""
    finite = np.isfinite(pose).all(axis=-1)
    return [pose[[a, b]] for a, b in limbs if finite[a] and finite[b]]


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
    centres = _as_array(cameras.center, func, "cameras.center").reshape(-1, 3)
    rotations = _as_array(cameras.R, func, "cameras.R").reshape(-1, 3, 3)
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
    target = _target(path, func)
    skeleton = _skeleton(joints, func, "joints")
    estimates = _poses(
        np.zeros((0, skeleton.num_joints, 3)) if poses is None else poses,
        skeleton.num_joints,
        func,
        "poses",
        joints,
    )
    truth_skeleton = _skeleton(
        joints if truth_joints is None else truth_joints, func, "truth_joints"
    )
    gt = None
    if truth is not None:
        gt = _poses(truth, truth_skeleton.num_joints, func, "truth", truth_skeleton.name)
    labels = None
    if scores is not None:
        labels = _as_array(scores, func, "scores").reshape(-1)
        if labels.shape != (estimates.shape[0],):
            raise ValueError(
                f"{func}: scores has {labels.size} values, expected one per pose "
                f"({estimates.shape[0]})"
            )
    if (space_center is None) != (space_size is None):
        raise ValueError(f"{func}: give both space_center and space_size (mm) or neither")
    box = None
    if space_center is not None:
        center = _vector3(space_center, func, "space_center")
        size = _vector3(space_size, func, "space_size")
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
    return _save(figure, target)


def _draw_skeleton_3d(ax, pose: np.ndarray, limbs, colour: str, width, collection_type) -> None:
    # Thick estimates, thin ground truth: mplot3d orders artists by depth, so the widths
    # (not the drawing order) keep both visible where they agree.
    finite = np.isfinite(pose).all(axis=1)
    if not finite.any():
        return
    ax.scatter(*pose[finite].T, s=3 * width, color=colour, depthshade=False)
    segments = _limb_segments(pose, limbs)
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


# --- camera views ------------------------------------------------------------------------------
EVIDENCE_MODES = ("candidates", "heatmap", None)
_HEATMAP_STRIDE_PX = 4
# Thick estimates under the thin ground truth, so both stay visible where they agree; the
# small evidence dots on top of both.
_ZORDER_ESTIMATE, _ZORDER_TRUTH, _ZORDER_EVIDENCE = 2.5, 2.6, 2.7


def plot_views(
    path,
    frame,
    poses=None,
    joints: str = "canonical15",
    *,
    truth=None,
    truth_joints: str | None = None,
    evidence: str | None = "candidates",
    max_columns: int = 3,
    title: str | None = None,
) -> Path:
    """One panel per view of ``frame``: its 2D evidence and the reprojected skeletons, as PNG.

    Args:
        path: the PNG file (parent folders are made).
        frame: a :class:`~mvgnn.data.frame.Frame`; each panel is its view's image rectangle
            (``frame.cameras.image_size[v]`` = (w, h) px, y down).
        poses: estimates ``[P, J, 3]`` (mm, world), reprojected into every view, person ``k``
            in :func:`person_colour` ``(k)``; NaN joints and points behind a camera skipped.
        joints: the skeleton of ``poses``.
        truth: ground truth ``[Q, Jt, 3]`` (mm) in black; ``None``: ``frame.poses`` (in
            ``frame.pose_joints``) where the frame has them; ``False``: none.
        truth_joints: the skeleton of a given ``truth`` (default ``joints``).
        evidence: ``"candidates"``: the keypoint candidates as dots coloured by score and the
            person-centre candidates as crosses; ``"heatmap"``: the summed joint heatmaps
            (:class:`~mvgnn.data.heatmaps.AnalyticHeatmaps`, sampled every 4 px) as a grey
            background; ``None``: no evidence.
        max_columns: panels per row.
        title: the figure title.

    Returns:
        ``path`` as a :class:`~pathlib.Path`. Raises ValueError for bad input, before
        anything is written.
    """
    target = _target(path, "plot_views")
    figure = _views_figure(
        frame,
        poses,
        joints,
        truth=truth,
        truth_joints=truth_joints,
        evidence=evidence,
        max_columns=max_columns,
        title=title,
        func="plot_views",
    )
    return _save(figure, target)


def _views_figure(frame, poses, joints, *, truth, truth_joints, evidence, max_columns, title, func):
    """The :func:`plot_views` figure (unsaved); its axes are ``figure.axes[:V]`` in view order."""
    if not (hasattr(frame, "cameras") and hasattr(frame, "evidence")):
        raise ValueError(f"{func}: frame must be a mvgnn.data.frame.Frame, got {type(frame)}")
    if evidence not in EVIDENCE_MODES:
        raise ValueError(
            f"{func}: evidence {evidence!r} is not one of 'candidates', 'heatmap' or None"
        )
    if isinstance(max_columns, bool) or not isinstance(max_columns, int) or max_columns < 1:
        raise ValueError(f"{func}: max_columns must be a positive integer, got {max_columns!r}")
    skeleton = _skeleton(joints, func, "joints")
    estimates = None
    if poses is not None:
        estimates = _poses(poses, skeleton.num_joints, func, "poses", joints)
    gt, gt_skeleton = None, None
    if truth is None and frame.poses is not None:
        gt_skeleton = _skeleton(frame.pose_joints, func, "frame.pose_joints")
        gt = _poses(frame.poses, gt_skeleton.num_joints, func, "frame.poses", gt_skeleton.name)
    elif truth is not None and truth is not False:
        gt_skeleton = _skeleton(
            joints if truth_joints is None else truth_joints, func, "truth_joints"
        )
        gt = _poses(truth, gt_skeleton.num_joints, func, "truth", gt_skeleton.name)
    num_views = frame.num_views
    sizes = _as_array(frame.cameras.image_size, func, "frame.cameras.image_size").reshape(-1, 2)
    if sizes.shape[0] != num_views or not (sizes > 0).all():
        raise ValueError(
            f"{func}: frame.cameras.image_size must be [{num_views}, 2] positive (w, h) px, got "
            f"{sizes.tolist()}"
        )
    names = frame.view_names if frame.view_names is not None else list(range(num_views))
    background = _heatmap_images(frame, sizes) if evidence == "heatmap" else None
    estimate_px = _reproject(estimates, frame.cameras)
    truth_px = _reproject(gt, frame.cameras)

    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    columns = min(num_views, max_columns)
    rows = math.ceil(num_views / columns)
    panel_width = 4.0
    panel_height = panel_width * float((sizes[:, 1] / sizes[:, 0]).max())
    figure = Figure(
        figsize=(
            panel_width * columns + (1.0 if evidence == "candidates" else 0.0),
            panel_height * rows + 0.6,
        ),
        layout="constrained",
    )
    grid = figure.subplots(rows, columns, squeeze=False)
    panels = list(grid.ravel())
    candidates = None
    for v in range(num_views):
        ax = panels[v]
        width, height = sizes[v]
        if background is not None:
            image, extent = background[v]
            # A fixed scale (a full-score blob at 70% grey) keeps frames comparable and the
            # black ground truth visible on top of the blobs.
            ax.imshow(
                image,
                cmap="Greys",
                vmin=0.0,
                vmax=1.0 / 0.7,
                extent=extent,
                interpolation="bilinear",
                origin="upper",
            )
        if evidence == "candidates":
            keypoints, _, centres = frame.evidence.view(v)
            keypoints = _as_array(keypoints, func, "frame.evidence.keypoints")
            centres = _as_array(centres, func, "frame.evidence.centres")
            candidates = ax.scatter(
                keypoints[:, 0],
                keypoints[:, 1],
                c=keypoints[:, 2],
                s=6,
                cmap=_CANDIDATE_CMAP,
                vmin=0.0,
                vmax=1.0,
                linewidths=0,
                zorder=_ZORDER_EVIDENCE,
            )
            ax.scatter(
                centres[:, 0],
                centres[:, 1],
                c=centres[:, 2],
                s=40,
                marker="x",
                cmap=_CANDIDATE_CMAP,
                vmin=0.0,
                vmax=1.0,
                linewidths=1.2,
                zorder=_ZORDER_EVIDENCE,
            )
        if estimate_px is not None:
            for k, pose in enumerate(estimate_px[v]):
                _draw_skeleton_2d(ax, pose, skeleton.limbs, person_colour(k), 2.5, _ZORDER_ESTIMATE)
        if truth_px is not None:
            for pose in truth_px[v]:
                _draw_skeleton_2d(ax, pose, gt_skeleton.limbs, TRUTH_COLOUR, 1.0, _ZORDER_TRUTH)
        ax.add_patch(
            Rectangle((-0.5, -0.5), width, height, fill=False, edgecolor="#666666", linewidth=1.0)
        )
        margin = 0.02 * max(width, height)
        ax.set_xlim(-0.5 - margin, width - 0.5 + margin)
        ax.set_ylim(height - 0.5 + margin, -0.5 - margin)  # image y points down
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        name = str(names[v])
        ax.set_title(f"view {name}" if name.isdigit() else name, fontsize=10)
    for ax in panels[num_views:]:
        ax.set_axis_off()
    if candidates is not None:
        figure.colorbar(candidates, ax=panels[:num_views], shrink=0.6, label="candidate score")
    handles = []
    if estimate_px is not None:
        handles += [
            Line2D([], [], color=person_colour(k), label=f"estimate {k}")
            for k in range(min(estimates.shape[0], len(PERSON_COLOURS)))
        ]
    if truth_px is not None and gt.shape[0]:
        handles.append(Line2D([], [], color=TRUTH_COLOUR, label="ground truth"))
    if handles:
        figure.legend(
            handles=handles, loc="outside lower center", ncols=min(len(handles), 6), fontsize=8
        )
    if title:
        figure.suptitle(title)
    return figure


def _reproject(poses: np.ndarray | None, cameras) -> np.ndarray | None:
    """World poses ``[P, J, 3]`` mm -> pixels ``[V, P, J, 2]``; NaN behind a camera."""
    if poses is None:
        return None
    import torch

    from mvgnn.geometry import project

    num_people, num_joints = poses.shape[:2]
    points = torch.as_tensor(poses.reshape(-1, 3), dtype=torch.float64)
    pixels, depth = project(points, cameras, return_depth=True)
    pixels = pixels.detach().cpu().numpy().astype(np.float64)
    pixels[depth.detach().cpu().numpy() <= 0] = np.nan
    return pixels.reshape(pixels.shape[0], num_people, num_joints, 2)


def _draw_skeleton_2d(ax, pose: np.ndarray, limbs, colour: str, width: float, zorder) -> None:
    from matplotlib.collections import LineCollection

    finite = np.isfinite(pose).all(axis=1)
    if not finite.any():
        return
    segments = _limb_segments(pose, limbs)
    if segments:
        ax.add_collection(LineCollection(segments, colors=colour, linewidths=width, zorder=zorder))
    ax.scatter(
        pose[finite, 0], pose[finite, 1], s=width * 5, color=colour, linewidths=0, zorder=zorder
    )


def _heatmap_images(frame, sizes: np.ndarray) -> list[tuple[np.ndarray, tuple]]:
    """Per view, the sum of its 15 joint heatmaps on a 4 px grid and its imshow extent (px)."""
    import torch

    from mvgnn.data.heatmaps import CENTRE_CHANNEL, AnalyticHeatmaps

    stride = _HEATMAP_STRIDE_PX
    columns = math.ceil(float(sizes[:, 0].max()) / stride)
    rows = math.ceil(float(sizes[:, 1].max()) / stride)
    # Cell centres: cell (i, j) covers image px [stride j - 0.5, stride (j + 1) - 0.5).
    xs = stride * torch.arange(columns, dtype=torch.float64) + (stride - 1) / 2
    ys = stride * torch.arange(rows, dtype=torch.float64) + (stride - 1) / 2
    grid = torch.stack(torch.meshgrid(xs, ys, indexing="xy"), dim=-1).reshape(-1, 2)
    heatmaps = AnalyticHeatmaps(frame.evidence, frame.cameras.image_size, dtype=torch.float64)
    values = heatmaps.sample(grid.expand(frame.num_views, -1, -1))
    summed = values[..., :CENTRE_CHANNEL].sum(-1).reshape(frame.num_views, rows, columns)
    extent = (-0.5, stride * columns - 0.5, stride * rows - 0.5, -0.5)
    return [(summed[v].numpy(), extent) for v in range(frame.num_views)]


# --- training curves ---------------------------------------------------------------------------
def plot_found(stem, frame, found, *, truth=None, evidence="candidates", title=None):
    """Both pictures of one frame's result: ``<stem>_scene.png`` (:func:`plot_scene`: the
    capture space, cameras, the people found with their scores) and ``<stem>_views.png``
    (:func:`plot_views`: per view the reprojected skeletons over the evidence).

    ``found``: anything with ``poses [P, J, 3]`` mm, ``scores [P]`` and ``joints`` (a
    :class:`~mvgnn.pipeline.FramePoses`); ``truth``: as in :func:`plot_views` (None: the
    frame's ground truth where it has one, drawn in black in both pictures; False: none).
    Returns the two paths."""
    if truth is None and frame.poses is not None:
        truth, truth_joints = frame.poses, frame.pose_joints
    else:
        truth, truth_joints = (None if truth is False else truth), None
    scene = plot_scene(
        f"{stem}_scene.png", frame.cameras, found.poses, found.joints, truth=truth,
        truth_joints=truth_joints, scores=found.scores, space_center=frame.space_center,
        space_size=frame.space_size, camera_names=frame.view_names, title=title,
    )  # fmt: skip
    views = plot_views(
        f"{stem}_views.png", frame, found.poses, found.joints,
        truth=False if truth is None else truth, truth_joints=truth_joints, evidence=evidence,
        title=title,
    )  # fmt: skip
    return scene, views


def _metrics_file(metrics_csv, func: str) -> Path:
    if not isinstance(metrics_csv, (str, os.PathLike)):
        raise ValueError(f"{func}: metrics_csv must be a path, got {type(metrics_csv).__name__}")
    source = Path(metrics_csv)
    if source.is_dir():
        found = [p for p in source.glob("**/metrics.csv") if p.is_file()]
        if not found:
            raise ValueError(f"{func}: metrics_csv folder {str(source)!r} holds no metrics.csv")
        return max(found, key=lambda p: (p.stat().st_mtime, str(p)))
    if not source.is_file():
        raise ValueError(f"{func}: metrics_csv {str(source)!r} is not a file or a folder")
    return source


def _read_metrics(source: Path, keys, func: str) -> dict[str, tuple[list[float], list[float]]]:
    """``{column: (steps, values)}`` of the non-empty, finite cells of each requested column."""
    with open(source, newline="") as handle:
        reader = csv.DictReader(handle)
        columns = list(reader.fieldnames or [])
        if "step" not in columns:
            raise ValueError(
                f"{func}: metrics_csv {str(source)!r} has no 'step' column (columns: {columns}); "
                "expected a Lightning CSVLogger metrics.csv"
            )
        if keys is None:
            wanted = [c for c in columns if c not in ("epoch", "step")]
        else:
            wanted = [keys] if isinstance(keys, str) else [str(k) for k in keys]
            missing = [k for k in wanted if k not in columns]
            if missing:
                raise ValueError(
                    f"{func}: keys {missing} are not columns of metrics_csv {str(source)!r} "
                    f"(columns: {columns})"
                )
        series = {key: ([], []) for key in wanted}
        for line, row in enumerate(reader, start=2):
            step_cell = (row.get("step") or "").strip()
            if not step_cell:
                continue
            try:
                step = float(step_cell)
                cells = {key: (row.get(key) or "").strip() for key in wanted}
                numbers = {key: float(cell) for key, cell in cells.items() if cell}
            except ValueError:
                raise ValueError(
                    f"{func}: metrics_csv {str(source)!r} line {line} has a non-numeric cell"
                ) from None
            for key, value in numbers.items():
                if math.isfinite(value):
                    series[key][0].append(step)
                    series[key][1].append(value)
    if keys is None:
        series = {key: values for key, values in series.items() if values[0]}
    if not series:
        raise ValueError(f"{func}: metrics_csv {str(source)!r} has no metric values to plot")
    return series


def _family(column: str) -> str:
    """``train/loss``, ``val/loss`` and ``train/loss_epoch`` -> ``loss``: one subplot each."""
    stage, _, rest = column.partition("/")
    name = rest if rest and stage in _STAGES else column
    for stage in _STAGES:
        if not rest and name.startswith(f"{stage}_"):
            name = name[len(stage) + 1 :]
    for suffix in _LIGHTNING_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            name = name[: -len(suffix)]
    return name


def plot_training_curves(
    path, metrics_csv, keys: Sequence[str] | None = None, *, title: str | None = None
) -> Path:
    """The metrics of a Lightning ``CSVLogger`` run against the training step, as PNG.

    Args:
        path: the PNG file (parent folders are made).
        metrics_csv: a ``metrics.csv`` (columns ``epoch``, ``step`` and one per metric; empty
            cells where a metric was not logged at that step), or a folder: the newest
            ``**/metrics.csv`` under it.
        keys: the columns to plot (default every column but ``epoch`` and ``step`` that holds
            a value). Columns of one family (``train/loss``, ``val/loss``) share a subplot.
        title: the figure title (default the CSV's path).

    Returns:
        ``path`` as a :class:`~pathlib.Path`. Raises ValueError for a missing file, a CSV
        without a ``step`` column or without a requested key, before anything is written.
    """
    func = "plot_training_curves"
    target = _target(path, func)
    source = _metrics_file(metrics_csv, func)
    series = _read_metrics(source, keys, func)
    families: dict[str, list[str]] = {}
    for column in series:
        families.setdefault(_family(column), []).append(column)

    from matplotlib.figure import Figure

    columns = min(len(families), 2)
    rows = math.ceil(len(families) / columns)
    figure = Figure(figsize=(6.0 * columns, 3.2 * rows + 0.5), layout="constrained")
    panels = list(figure.subplots(rows, columns, squeeze=False).ravel())
    for ax, (family, members) in zip(panels, families.items(), strict=False):
        positive = True
        for column in members:
            steps, values = series[column]
            positive = positive and bool(values) and min(values) > 0
            # Sparse series (validation: one value an epoch) read better as dots on a line.
            marker = "o" if len(values) <= 50 else None
            ax.plot(steps, values, marker=marker, markersize=3, linewidth=1.2, label=column)
            if not values:
                ax.text(
                    0.5,
                    0.5,
                    f"{column}: no values logged",
                    transform=ax.transAxes,
                    ha="center",
                    va="center",
                    fontsize=8,
                )
        values = [v for column in members for v in series[column][1]]
        if positive and values and max(values) / min(values) > 100:
            ax.set_yscale("log")
        ax.set_title(family, fontsize=10)
        ax.set_xlabel("step")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    for ax in panels[len(families) :]:
        ax.set_axis_off()
    figure.suptitle(title if title is not None else str(source), fontsize=10)
    return _save(figure, target)
