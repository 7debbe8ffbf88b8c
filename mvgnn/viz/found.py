"""Both pictures of one frame's result (:func:`plot_found`): the scene of
:mod:`~mvgnn.viz.scene` and the views of :mod:`~mvgnn.viz.views`, the people found in the
colours of both and the frame's ground truth in black."""

from __future__ import annotations

from mvgnn.viz.scene import plot_scene
from mvgnn.viz.views import plot_views

__all__ = ["plot_found"]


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
        f"{stem}_scene.png",
        frame.cameras,
        found.poses,
        found.joints,
        truth=truth,
        truth_joints=truth_joints,
        scores=found.scores,
        space_center=frame.space_center,
        space_size=frame.space_size,
        camera_names=frame.view_names,
        title=title,
    )
    views = plot_views(
        f"{stem}_views.png",
        frame,
        found.poses,
        found.joints,
        truth=False if truth is None else truth,
        truth_joints=truth_joints,
        evidence=evidence,
        title=title,
    )
    return scene, views
