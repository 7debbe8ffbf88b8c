"""The initial-pose estimators by name, for configs: ``{"name": ..., **settings}``.

Every estimator is a callable ``(frame, centres [P, 3] mm) -> InitialPoses`` (poses
``[P, J, 3]`` mm in ``frame.evidence.joints``, NaN where a joint was not found; confidence
``[P, J]`` in [0, 1]):

* ``triangulation``: :class:`~mvgnn.models.initial_pose.TriangulationPoseEstimator`
  (learning-free; settings are its arguments).
* ``heatmap_fusion``: :class:`~mvgnn.models.heatmap_fusion.HeatmapFusionPoseEstimator`
  (learning-free; settings are its arguments).
* ``volumetric``: a trained :class:`~mvgnn.models.volumetric.VolumetricPoseModule`
  (``checkpoint``: its local file, or ``shipped`` / ``shipped:NAME`` for a packaged one;
  loaded by :func:`mvgnn.checkpoints.load_module`).
* ``ground_truth``: the ground-truth pose of the person whose root is nearest each centre
  (training and oracle rows only: it needs the frame's ground truth).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch
from torch import Tensor

from mvgnn.data.frame import Frame
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.skeletons import mid_hip

__all__ = ["ESTIMATORS", "GroundTruthPoseEstimator", "build_estimator"]

ESTIMATORS = ("triangulation", "heatmap_fusion", "volumetric", "ground_truth")


class GroundTruthPoseEstimator:
    """The oracle: for each centre, the ground-truth pose whose root is nearest (confidence
    1 where the joint is known)."""

    def __call__(self, frame: Frame, centres: Tensor) -> InitialPoses:
        if frame.poses is None or frame.pose_joints != frame.evidence.joints:
            raise ValueError(
                f"ground_truth estimator: frame {frame.index} of {frame.source!r} has no "
                f"ground truth in {frame.evidence.joints!r}"
            )
        dtype = frame.cameras.dtype
        centres = torch.as_tensor(centres, dtype=dtype).reshape(-1, 3)
        truth = frame.poses.to(dtype)
        if truth.shape[0] == 0:
            num_joints = truth.shape[1]
            nan = torch.full((centres.shape[0], num_joints, 3), float("nan"), dtype=dtype)
            return InitialPoses(nan, torch.zeros(nan.shape[:2], dtype=dtype))
        nearest = torch.cdist(centres, mid_hip(truth, frame.pose_joints).to(dtype)).argmin(1)
        poses = truth[nearest]
        return InitialPoses(poses, torch.isfinite(poses).all(-1).to(dtype))


def build_estimator(spec: Mapping | str) -> Callable[[Frame, Tensor], InitialPoses]:
    """The estimator of ``spec`` (a name, or ``{"name": ..., **settings}``); a setting the
    estimator does not take is a ValueError naming it."""
    spec = {"name": spec} if isinstance(spec, str) else dict(spec)
    name = spec.get("name")
    try:
        return _build_estimator(dict(spec))
    except TypeError as error:
        if "unexpected keyword argument" not in str(error):
            raise
        raise ValueError(f"initial_estimator: {name}: {error}") from None


def _build_estimator(spec: dict) -> Callable[[Frame, Tensor], InitialPoses]:
    name = spec.pop("name", None)
    if name == "triangulation":
        from mvgnn.models.initial_pose import TriangulationPoseEstimator

        return TriangulationPoseEstimator(**spec)
    if name == "heatmap_fusion":
        from mvgnn.models.heatmap_fusion import HeatmapFusionPoseEstimator

        return HeatmapFusionPoseEstimator(**spec)
    if name == "volumetric":
        from mvgnn.models.volumetric import VolumetricPoseModule

        checkpoint = spec.pop("checkpoint", None)
        if not checkpoint:
            raise ValueError("initial_estimator: name volumetric needs a checkpoint")
        if spec:
            raise ValueError(f"initial_estimator: volumetric takes no settings {sorted(spec)}")
        from mvgnn.checkpoints import load_module

        module = load_module(
            checkpoint, VolumetricPoseModule, "initial_estimator.checkpoint",
            shipped_default="volumetric",
        )  # fmt: skip
        return module.eval().estimate
    if name == "ground_truth":
        if spec:
            raise ValueError(f"initial_estimator: ground_truth takes no settings {sorted(spec)}")
        return GroundTruthPoseEstimator()
    raise ValueError(f"initial_estimator: name {name!r} is not one of {ESTIMATORS}")
