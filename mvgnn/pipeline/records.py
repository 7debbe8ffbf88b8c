"""What the pipeline gives for one frame: :class:`FramePoses`."""

from __future__ import annotations

from dataclasses import dataclass, field

from torch import Tensor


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
        milliseconds: time per stage on this frame (``evidence``, ``localise``,
            ``refine_centres``, ``initial_poses``, ``prg``).
    """

    poses: Tensor
    scores: Tensor
    centres: Tensor
    initial: Tensor
    joint_confidence: Tensor
    missing: Tensor
    joints: str
    milliseconds: dict[str, float] = field(default_factory=dict)
