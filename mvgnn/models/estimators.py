"""The initial-pose estimators, as Hydra ``_target_`` configs.

Every estimator is a callable ``(frame, centres [P, 3] mm) -> InitialPoses`` (poses
``[P, J, 3]`` mm in ``frame.evidence.joints``, NaN where a joint was not found; confidence
``[P, J]`` in [0, 1]), built by :func:`build_estimator` from a spec:

* ``{_target_: ..., **settings}``: instantiated by Hydra (``hydra.utils.instantiate``), so
  any importable class or factory that makes such a callable is an estimator, e.g.
  ``{_target_: mvgnn.models.heatmap_fusion.HeatmapFusionPoseEstimator}``
  (``conf/pose_stage/`` holds the shipped ones).
* ``{name: ..., **settings}`` (or the name alone): the short form that pipeline presets,
  command lines (``estimator.name=heatmap_fusion``) and the hyperparameters of trained PRGs
  use; the name stands for the ``_target_`` of :data:`ESTIMATORS`:

  * ``triangulation``: :class:`~mvgnn.models.initial_pose.TriangulationPoseEstimator`
    (learning-free; settings are its arguments).
  * ``heatmap_fusion``: :class:`~mvgnn.models.heatmap_fusion.HeatmapFusionPoseEstimator`
    (learning-free; settings are its arguments).
  * ``volumetric``: :func:`volumetric_estimator`, a trained
    :class:`~mvgnn.models.volumetric.VolumetricPoseModule` (``checkpoint``: its local file,
    or ``shipped`` / ``shipped:NAME`` for a packaged one; loaded by
    :func:`mvgnn.checkpoints.load_module`).
  * ``ground_truth``: :class:`GroundTruthPoseEstimator`, the ground-truth pose of the person
    whose root is nearest each centre (training and oracle rows only: it needs the frame's
    ground truth).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping

import torch
from torch import Tensor

from mvgnn.data.frame import Frame
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.skeletons import mid_hip

__all__ = ["ESTIMATORS", "GroundTruthPoseEstimator", "build_estimator", "volumetric_estimator"]

#: The ``_target_`` each estimator name stands for (``{name: ...}`` specs).
ESTIMATORS: dict[str, str] = {
    "triangulation": "mvgnn.models.initial_pose.TriangulationPoseEstimator",
    "heatmap_fusion": "mvgnn.models.heatmap_fusion.HeatmapFusionPoseEstimator",
    "volumetric": "mvgnn.models.estimators.volumetric_estimator",
    "ground_truth": "mvgnn.models.estimators.GroundTruthPoseEstimator",
}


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


def volumetric_estimator(checkpoint: str | None = None) -> Callable[[Frame, Tensor], InitialPoses]:
    """The initial poses of a trained :class:`~mvgnn.models.volumetric.VolumetricPoseModule`
    (``checkpoint``: a local file, ``shipped`` or ``shipped:NAME``), in eval mode."""
    if not checkpoint:
        raise ValueError("initial_estimator: volumetric needs a checkpoint")
    from mvgnn.checkpoints import load_module
    from mvgnn.models.volumetric import VolumetricPoseModule

    module = load_module(
        checkpoint,
        VolumetricPoseModule,
        "initial_estimator.checkpoint",
        shipped_default="volumetric",
    )
    return module.eval().estimate


def build_estimator(spec: Mapping | str) -> Callable[[Frame, Tensor], InitialPoses]:
    """The estimator of ``spec``: ``{"_target_": ..., **settings}`` (instantiated by Hydra),
    ``{"name": ..., **settings}`` or a name (the ``_target_`` of :data:`ESTIMATORS`).

    Raises:
        ValueError: one line naming the estimator: an unknown name, both a ``name`` and a
            ``_target_``, a ``_target_`` that cannot be imported, a setting the estimator
            does not take (or a required one missing).
    """
    spec = {"name": spec} if isinstance(spec, str) else dict(spec)
    name = spec.pop("name", None)
    target = spec.get("_target_")
    if name is not None and target is not None:
        raise ValueError(
            f"initial_estimator: both name {name!r} and _target_ {target!r} are set; give one "
            f"(name {name} is short for _target_ {ESTIMATORS.get(name, '?')}; a _target_ over "
            "a preset's name: estimator={name:null,_target_:...})"
        )
    if target is None:
        if name not in ESTIMATORS:
            raise ValueError(f"initial_estimator: name {name!r} is not one of {tuple(ESTIMATORS)}")
        spec["_target_"] = target = ESTIMATORS[name]
    label = name or target
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    try:
        # Plain dicts and lists for the estimators' settings, as a config-less call gives.
        return instantiate(spec, _convert_="all")
    except InstantiationException as error:
        cause = error.__cause__
        if str(error).startswith("Error locating target") or isinstance(cause, ImportError):
            raise ValueError(
                f"initial_estimator: _target_ {target!r} cannot be imported "
                f"({' '.join(str(cause or error).split())})"
            ) from None
        if isinstance(cause, TypeError) and re.search(_ARGUMENT_ERROR, str(cause)):
            raise ValueError(f"initial_estimator: {label}: {cause}") from None
        if isinstance(cause, Exception):
            raise cause from None  # the estimator's own error (a bad value, a checkpoint's)
        raise ValueError(f"initial_estimator: {label}: {error}") from None


_ARGUMENT_ERROR = r"unexpected keyword|missing \d+ required|takes (no|\d+) (positional )?arg"
