"""A 2D detector's noise, and synthetic 2D evidence drawn from it.

Image-free training (VoxelPose's recipe) turns 3D poses placed in a rig's space into the
2D evidence a real detector would give: each ground-truth joint projected into each view,
then degraded the way a detector degrades it. :class:`DetectionNoiseModel` holds the
parameters of that degradation (plain values, YAML-ready); :func:`synthesize_evidence` draws
one frame of :class:`~mvgnn.data.frame.Evidence2D` from it, in the canonical 15-joint set.

Per view the model has:

* **truncation**: a joint projected outside the image, outside the camera's field of view
  (which strong distortion would fold back into the image) or behind the camera is not
  detected;
* **occlusion**: a joint whose pixel falls inside the projected body of another person
  nearer the camera (capsules around that person's limbs, torso and head, their radii in mm
  scaled by ``focal / depth``) is lost with ``occlusion_miss_rate``, otherwise its jitter
  is scaled by ``occlusion_jitter_scale`` and its score by ``occlusion_score_scale``;
* **misses**: a whole person is missed in a view with ``person_miss_rate`` (real detectors
  lose people, not only joints), and each remaining joint with its type's ``miss_rate``;
* **shared offset**: each person's joint moved in 3D by a Gaussian offset of
  ``offset_mm[j]`` mm per axis, drawn once per frame, so that every view sees the same
  displaced point (the error the views agree on; the per-view terms below come on top);
* **jitter**: Gaussian, ``sigma = jitter_px[j] * (depth / reference_depth_mm) **
  jitter_depth_exponent`` px per axis, with a share ``outlier_rate`` of joints drawn
  ``outlier_scale`` times wider (real detectors' errors are heavy-tailed), plus an offset of
  length ``bias_px[j]`` (same depth scaling) in a random direction;
* **false candidates**: per view and joint type a Poisson number (mean ``false_rate[j]``) of
  extra candidates, a share ``false_near_fraction`` of them near some person's joint (of any
  type: detectors confuse body parts), the rest anywhere in the image;
* **false persons**: per view a Poisson number (mean ``false_person_rate``) of whole
  hallucinated (or unannotated) people: a pose placed at a random depth along a random
  pixel's ray, seen by that view only, each joint detected with ``false_person_joint_rate``
  and scored like a true candidate (the real false persons are mostly people the ground
  truth leaves out, detected as confidently as the annotated ones);
* **scores**: Beta distributions, per joint type for true candidates, one for the other
  false candidates.

The person-centre candidates are the root (``hip_centre``) candidates, with the same noise;
false root candidates are the false centres.

:func:`detection_statistics` measures the same quantities on any evidence against ground
truth (real detections or synthetic ones), which is how the shipped parameters were fitted to
the real Shelf OpenPose detections (``experiments/fit_noise_model.py``) and how they are
checked.

The package's modules: :mod:`~mvgnn.data.noise.model` (the parameters),
:mod:`~mvgnn.data.noise.occlusion`, :mod:`~mvgnn.data.noise.synthesis` and
:mod:`~mvgnn.data.noise.body25` (real BODY_25 candidates in canonical15).
"""

from mvgnn.data.noise import body25, model, occlusion, synthesis
from mvgnn.data.noise.body25 import *  # noqa: F403
from mvgnn.data.noise.model import *  # noqa: F403
from mvgnn.data.noise.occlusion import *  # noqa: F403
from mvgnn.data.noise.synthesis import *  # noqa: F403

__all__ = [*body25.__all__, *model.__all__, *occlusion.__all__, *synthesis.__all__]
