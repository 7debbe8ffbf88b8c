"""Synthetic multi-person scenes in a real rig's space: the image-free training data.

The recipe of VoxelPose / Faster VoxelPose / PlaneSweepPose: take real 3D poses from a pose
bank, turn each about the vertical axis through its root, place the people on the floor of
the rig's capture space (apart from each other, each seen by at least two cameras, and now
and then close to someone else), project them through the real cameras and turn the
projections into noisy 2D evidence (:func:`mvgnn.data.noise.synthesize_evidence`).

* :func:`capture_space_from_cameras`: where a config gives no capture space, the box over
  the floor region that enough cameras see.
* :class:`SceneSampler`: one scene's poses ``[P, 15, 3]`` (canonical15, mm, world, z up)
  from a :class:`numpy.random.Generator`, by bounded rejection sampling.
* :class:`SyntheticFrames`: a streaming, seeded ``IterableDataset`` of :class:`Frame` s.
* :class:`RigSampler`: random calibrated rigs (3-8 cameras in ring, arc, corner or mixed
  layouts), to train across rigs.

World convention: z up, the floor at ``z = floor_z`` (0 by default), lengths in mm.

The package's modules: :mod:`~mvgnn.data.synthetic.visibility`,
:mod:`~mvgnn.data.synthetic.space` (the capture space), :mod:`~mvgnn.data.synthetic.scenes`
(the sampler), :mod:`~mvgnn.data.synthetic.frames` (the dataset, the validation scenes) and
:mod:`~mvgnn.data.synthetic.rigs` (random rigs).
"""

from mvgnn.data.synthetic.frames import (
    EvidenceFn,
    RandomRigFrames,
    SyntheticFrames,
    checked_noise_levels,
    validation_scenes,
)
from mvgnn.data.synthetic.rigs import RIG_LAYOUTS, RigSampler
from mvgnn.data.synthetic.scenes import (
    CANONICAL_JOINTS,
    ROOT,
    Scene,
    SceneSampler,
    SceneSamplingError,
)
from mvgnn.data.synthetic.space import capture_space_from_cameras
from mvgnn.data.synthetic.visibility import FOV_SLACK, MIN_DEPTH_MM, visible_in_views

__all__ = [
    "CANONICAL_JOINTS",
    "FOV_SLACK",
    "MIN_DEPTH_MM",
    "RIG_LAYOUTS",
    "ROOT",
    "EvidenceFn",
    "RandomRigFrames",
    "RigSampler",
    "Scene",
    "SceneSampler",
    "SceneSamplingError",
    "SyntheticFrames",
    "capture_space_from_cameras",
    "checked_noise_levels",
    "validation_scenes",
    "visible_in_views",
]
