"""The whole method on one frame: localise people, estimate their initial poses, refine them.

:class:`PosePipeline` chains the stages of the paper (figure 2): a matcher (MMG, or the
epipolar / ground-truth baselines) gives coarse centres, an optional refiner (CRG or the
MLP-Baseline) refines them, an initial-pose estimator (:mod:`mvgnn.models.estimators`) gives
each person's pose and an optional PRG refines it. Every stage is a module the user picked;
the pipeline only passes results along and times each stage.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch import Tensor

from mvgnn.data.frame import Frame
from mvgnn.models.initial_pose import InitialPoses
from mvgnn.models.prg import fill_missing_joints, joint_height_template

__all__ = ["FramePoses", "PosePipeline"]


@dataclass
class FramePoses:
    """The people found in one frame.

    Every pose is complete: a joint the initial estimator did not find starts at its
    nearest found joint, or from a template at the person's centre when nothing of the
    person was found (:func:`~mvgnn.models.prg.fill_missing_joints`, the start PRG
    refines); it is flagged in ``missing`` and, without PRG, has confidence 0.

    Attributes:
        poses: ``[P, J, 3]`` mm (world) in ``joints``.
        scores: ``[P]`` the person scores (the centre score, times PRG's person confidence
            when a PRG ran).
        centres: ``[P, 3]`` mm, the person centres the poses were estimated at.
        initial: ``[P, J, 3]`` mm, the initial poses before PRG (= ``poses`` without PRG).
        joint_confidence: ``[P, J]`` in [0, 1] (PRG's, else the initial estimator's).
        missing: ``[P, J]`` bool, the joints the initial estimator did not find.
        joints: the skeleton name of the poses.
        milliseconds: time per stage on this frame (``localise``, ``refine_centres``,
            ``initial_poses``, ``prg``).
    """

    poses: Tensor
    scores: Tensor
    centres: Tensor
    initial: Tensor
    joint_confidence: Tensor
    missing: Tensor
    joints: str
    milliseconds: dict[str, float] = field(default_factory=dict)


class PosePipeline:
    """Matcher (+ centre refiner) -> initial-pose estimator (+ PRG), on one frame at a time.

    Args:
        matcher: an :class:`~mvgnn.models.mmg.MMGModule` (any matcher mode).
        estimator: ``(frame, centres [P, 3]) -> InitialPoses``.
        refiner: optional CRG / MLP-Baseline module (``refine(frame, proposals)``).
        prg: optional :class:`~mvgnn.models.prg.PRGModule`.
    """

    def __init__(
        self,
        matcher,
        estimator: Callable[[Frame, Tensor], InitialPoses],
        refiner=None,
        prg=None,
    ):
        self.matcher = matcher
        self.estimator = estimator
        self.refiner = refiner
        self.prg = prg
        self.template = joint_height_template()

    @classmethod
    def shipped(cls, matcher: str = "mmg", refiner: bool = True, prg: bool = True) -> PosePipeline:
        """The chain of the modules shipped in :mod:`mvgnn.assets` (trained on synthetic
        Shelf-rig scenes): ``matcher`` ``"mmg"`` (the shipped MMG, with the shipped CRG if
        ``refiner``) or ``"epipolar"`` (threshold 0.8, chosen on synthetic Shelf-rig
        validation scenes; no CRG), the triangulation estimator, and the shipped PRG if
        ``prg``."""
        from mvgnn.assets import checkpoint_path
        from mvgnn.models.crg import CRGModule
        from mvgnn.models.initial_pose import TriangulationPoseEstimator
        from mvgnn.models.mmg import MMGModule
        from mvgnn.models.prg import PRGModule

        if matcher not in ("mmg", "epipolar"):
            raise ValueError(f"PosePipeline.shipped: matcher {matcher!r} is not mmg or epipolar")
        crg = None
        if matcher == "epipolar":
            match = MMGModule(matcher="epipolar")
            match.hparams.threshold = 0.8
        else:
            match = MMGModule.load_from_checkpoint(checkpoint_path("mmg")).eval()
            if refiner:
                crg = CRGModule.load_from_checkpoint(checkpoint_path("crg")).eval()
        refine = None
        if prg:
            refine = PRGModule.load_from_checkpoint(checkpoint_path("prg"), map_location="cpu")
            refine = refine.eval()
        return cls(match, TriangulationPoseEstimator(), refiner=crg, prg=refine)

    def centres(self, frame: Frame) -> tuple[Tensor, Tensor, dict[str, float]]:
        """The person centres ``[P, 3]`` (mm) and scores ``[P]`` of ``frame``, and the
        milliseconds of each localisation stage."""
        ms = {}
        start = time.perf_counter()
        with torch.inference_mode():
            proposals = self.matcher.localize(frame)
            ms["localise"] = 1e3 * (time.perf_counter() - start)
            centres, scores = proposals.centres, proposals.scores
            if self.refiner is not None:
                start = time.perf_counter()
                refined = self.refiner.refine(frame, proposals)
                centres, scores = refined.centres, refined.scores
                ms["refine_centres"] = 1e3 * (time.perf_counter() - start)
        dtype = frame.cameras.dtype
        return centres.to(dtype).reshape(-1, 3), scores.to(dtype).reshape(-1), ms

    @torch.inference_mode()
    def poses_at(self, frame: Frame, centres: Tensor, scores: Tensor | None = None) -> FramePoses:
        """The pose stage alone: poses of the people at ``centres [P, 3]`` (mm), e.g. the
        ground-truth roots for an oracle-localisation row."""
        dtype = frame.cameras.dtype
        centres = torch.as_tensor(centres, dtype=dtype).reshape(-1, 3)
        scores = torch.ones(centres.shape[0], dtype=dtype) if scores is None else scores
        ms = {}
        start = time.perf_counter()
        initial = self.estimator(frame, centres)
        ms["initial_poses"] = 1e3 * (time.perf_counter() - start)
        if self.prg is None:
            start_poses, missing = fill_missing_joints(
                initial.poses.to(dtype), centres, self.template, frame.evidence.joints
            )
            confidence = torch.nan_to_num(initial.confidence.to(dtype)) * ~missing
            poses = start_poses
        else:
            # PRG fills the missing joints itself (the same rule) and starts from them.
            start = time.perf_counter()
            refined = self.prg.refine(frame, centres, initial, drop_unsure=False)
            ms["prg"] = 1e3 * (time.perf_counter() - start)
            keep = self.prg.confident(refined.person_confidence)
            missing = ~torch.isfinite(initial.poses).all(-1)[keep]
            centres, scores = centres[keep], scores[keep]
            poses, confidence = refined.poses[keep].to(dtype), refined.joint_confidence[keep]
            start_poses = refined.initial[keep].to(dtype)
            scores = scores * refined.person_confidence[keep].to(dtype)
        return FramePoses(
            poses, scores, centres, start_poses, confidence, missing, frame.evidence.joints, ms
        )

    def __call__(self, frame: Frame) -> FramePoses:
        """The people of ``frame``: centres, then poses."""
        centres, scores, ms = self.centres(frame)
        out = self.poses_at(frame, centres, scores)
        out.milliseconds = ms | out.milliseconds
        return out
