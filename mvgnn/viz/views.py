"""The camera views (:func:`plot_views`): one panel per camera image, its 2D evidence
(candidates or heatmaps) with the estimated and true skeletons reprojected into it, pixels."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mvgnn.viz import common
from mvgnn.viz.common import PERSON_COLOURS, TRUTH_COLOUR, person_colour

__all__ = ["EVIDENCE_MODES", "plot_views"]

_CANDIDATE_CMAP = "viridis"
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
    target = common.png_target(path, "plot_views")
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
    return common.save_png(figure, target)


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
    skeleton = common.checked_skeleton(joints, func, "joints")
    estimates = None
    if poses is not None:
        estimates = common.checked_poses(poses, skeleton.num_joints, func, "poses", joints)
    gt, gt_skeleton = None, None
    if truth is None and frame.poses is not None:
        gt_skeleton = common.checked_skeleton(frame.pose_joints, func, "frame.pose_joints")
        gt = common.checked_poses(
            frame.poses, gt_skeleton.num_joints, func, "frame.poses", gt_skeleton.name
        )
    elif truth is not None and truth is not False:
        gt_skeleton = common.checked_skeleton(
            joints if truth_joints is None else truth_joints, func, "truth_joints"
        )
        gt = common.checked_poses(truth, gt_skeleton.num_joints, func, "truth", gt_skeleton.name)
    num_views = frame.num_views
    sizes = common.checked_array(
        frame.cameras.image_size, func, "frame.cameras.image_size"
    ).reshape(-1, 2)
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
            keypoints = common.checked_array(keypoints, func, "frame.evidence.keypoints")
            centres = common.checked_array(centres, func, "frame.evidence.centres")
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
    segments = common.limb_segments(pose, limbs)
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
