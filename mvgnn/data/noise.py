"""A 2D detector's noise, and synthetic 2D evidence drawn from it.

Image-free training (VoxelPose's recipe) turns 3D poses placed in a rig's space into the
2D evidence a real detector would give: each ground-truth joint projected into each view,
then degraded the way a detector degrades it. :class:`DetectionNoiseModel` holds the
parameters of that degradation (plain values, YAML-ready); :func:`synthesize_evidence` draws
one frame of :class:`~mvgnn.data.frame.Evidence2D` from it, in the canonical 15-joint set.

Per view the model has:

* **truncation**: a joint projected outside the image (or behind the camera) is not
  detected;
* **occlusion**: a joint whose pixel falls inside the projected body of another person
  nearer the camera (capsules around that person's limbs, torso and head, their radii in mm
  scaled by ``focal / depth``) is lost with ``occlusion_miss_rate``, otherwise its jitter
  is scaled by ``occlusion_jitter_scale`` and its score by ``occlusion_score_scale``;
* **misses**: a whole person is missed in a view with ``person_miss_rate`` (real detectors
  lose people, not only joints), and each remaining joint with its type's ``miss_rate``;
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
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import yaml
from torch import Tensor

from mvgnn.data.frame import Evidence2D
from mvgnn.geometry import Camera, project
from mvgnn.skeletons import get_skeleton

__all__ = [
    "BODY25_TO_CANONICAL15_CANDIDATES",
    "DEFAULT_NOISE_MODEL_PATH",
    "DetectionNoiseModel",
    "NoiseModelError",
    "canonical15_candidates",
    "occlusion_mask",
    "synthesize_evidence",
]

JOINTS = "canonical15"
_SKELETON = get_skeleton(JOINTS)
NUM_JOINTS = _SKELETON.num_joints
ROOT = _SKELETON.index("hip_centre")
DEFAULT_NOISE_MODEL_PATH = Path(__file__).resolve().parent.parent / "assets" / "noise_shelf.yaml"

#: The one BODY_25 joint whose candidates stand for each canonical15 joint (canonical order):
#: Neck -> shoulder_centre, LEar -> head_centre, MidHip -> hip_centre, limbs by name. For the
#: head, the left ear fits the Shelf ground-truth head centre best among Nose, LEar, REar on
#: frames 0-149 (nearest-candidate median 22.8 / 39.7 / 56.7 px, missed within 50 px
#: 24 % / 35 % / 56 %; see experiments/results/noise_model.md).
BODY25_TO_CANONICAL15_CANDIDATES: tuple[int, ...] = (
    1, 18, 8,  # neck, left ear, mid hip
    5, 6, 7, 12, 13, 14,  # left shoulder, elbow, wrist, hip, knee, ankle
    2, 3, 4, 9, 10, 11,  # right ones
)  # fmt: skip

# Joints nearer than this to the camera plane (mm) count as behind it.
_MIN_DEPTH_MM = 100.0

# Occlusion capsules: the canonical15 limbs plus the two flanks of the torso (shoulder to
# hip), so that the torso is covered by the spine capsule and its sides.
_SEGMENTS = (*_SKELETON.limbs, (3, 6), (9, 12))
_SEGMENT_KIND = tuple(
    "torso" if s == (0, 2) else "head" if s == (0, 1) else "limb" for s in _SEGMENTS
)

# A generic standing person (canonical15, mm, floor at z = 0, facing +x, left = +y): the
# false-person template when a scene has nobody to copy and no pose pool is passed.
_STANDING_TEMPLATE = np.array(
    [
        [0, 0, 1450], [0, 0, 1640], [0, 0, 950],
        [0, 180, 1420], [0, 200, 1130], [0, 210, 860], [0, 100, 950], [0, 110, 510], [0, 110, 80],
        [0, -180, 1420], [0, -200, 1130], [0, -210, 860], [0, -100, 950], [0, -110, 510],
        [0, -110, 80],
    ],
    dtype=np.float64,
)  # fmt: skip


class NoiseModelError(ValueError):
    """Noise-model parameters that cannot be used; the message names the source and field."""


# --- the parameters -----------------------------------------------------------------------


def _per_joint(value: float) -> tuple[float, ...]:
    return (float(value),) * NUM_JOINTS


_PROBABILITY = (0.0, 1.0)
# field -> (low, high, per_joint); bounds inclusive, None = unbounded.
_RANGES: dict[str, tuple[float | None, float | None, bool]] = {
    "jitter_px": (0.0, None, True),
    "bias_px": (0.0, None, True),
    "miss_rate": (*_PROBABILITY, True),
    "person_miss_rate": (*_PROBABILITY, False),
    "false_rate": (0.0, None, True),
    "true_score_mean": (0.0, 1.0, True),
    "reference_depth_mm": (0.0, None, False),
    "jitter_depth_exponent": (None, None, False),
    "outlier_rate": (*_PROBABILITY, False),
    "outlier_scale": (1.0, None, False),
    "false_near_fraction": (*_PROBABILITY, False),
    "false_near_sigma_px": (0.0, None, False),
    "false_person_rate": (0.0, None, False),
    "false_person_joint_rate": (*_PROBABILITY, False),
    "false_person_min_depth_mm": (_MIN_DEPTH_MM, None, False),
    "false_person_max_depth_mm": (_MIN_DEPTH_MM, None, False),
    "true_score_concentration": (0.0, None, False),
    "false_score_mean": (0.0, 1.0, False),
    "false_score_concentration": (0.0, None, False),
    "occlusion_torso_radius_mm": (0.0, None, False),
    "occlusion_head_radius_mm": (0.0, None, False),
    "occlusion_limb_radius_mm": (0.0, None, False),
    "occlusion_depth_margin_mm": (0.0, None, False),
    "occlusion_miss_rate": (*_PROBABILITY, False),
    "occlusion_jitter_scale": (0.0, None, False),
    "occlusion_score_scale": (0.0, 1.0, False),
    "truncation_margin_px": (0.0, None, False),
}
# Means and concentrations of a Beta distribution must stay strictly inside their bounds.
_OPEN = {"true_score_mean", "false_score_mean", "true_score_concentration"}
_OPEN |= {"false_score_concentration", "reference_depth_mm"}


@dataclass(frozen=True)
class DetectionNoiseModel:
    """Parameters of a 2D keypoint detector's noise, per view (see the module docstring).

    Per-joint fields are 15-tuples in canonical15 order (shoulder_centre, head_centre,
    hip_centre, left shoulder .. ankle, right shoulder .. ankle). The field defaults are a
    generic, unfitted detector; :meth:`default` gives the parameters fitted to the real
    Shelf OpenPose detections, shipped in ``mvgnn/assets/noise_shelf.yaml``.

    Attributes:
        jitter_px: ``[15]`` std (px per axis) of the jitter at ``reference_depth_mm``.
        bias_px: ``[15]`` length (px at ``reference_depth_mm``, scaled with depth like the
            jitter) of an offset in a random direction added to each true candidate: the
            detector's joint and the ground truth's are not quite the same point (OpenPose's
            hips against Shelf's, say), which makes the error ring-shaped, not Gaussian.
        miss_rate: ``[15]`` probability that a visible, unoccluded joint is not detected.
        person_miss_rate: probability that a person is not detected at all in a view.
        false_rate: ``[15]`` mean number of false candidates per view and joint type.
        true_score_mean: ``[15]`` mean score of true candidates.
        reference_depth_mm: depth at which ``jitter_px`` holds (mm).
        jitter_depth_exponent: ``sigma ~ depth ** exponent`` (0 = the same px everywhere).
        outlier_rate, outlier_scale: share of joints whose jitter is ``outlier_scale`` wider.
        false_near_fraction: share of false candidates placed near a person's joint.
        false_near_sigma_px: their std (px per axis) around that joint.
        false_person_rate: mean number of false persons per view.
        false_person_joint_rate: probability that a joint of a false person is detected.
        false_person_min_depth_mm, false_person_max_depth_mm: depth range of false persons.
        true_score_concentration: Beta concentration ``a + b`` of the true scores.
        false_score_mean, false_score_concentration: Beta of the scores of the false
            candidates (those of false persons are drawn like true ones).
        occlusion_torso_radius_mm, occlusion_head_radius_mm, occlusion_limb_radius_mm: radii
            of an occluding person's capsules (spine; neck-head; limbs and torso flanks).
        occlusion_depth_margin_mm: an occluder must be this much nearer than the joint.
        occlusion_miss_rate: probability that an occluded joint is lost.
        occlusion_jitter_scale, occlusion_score_scale: what happens to the others.
        truncation_margin_px: joints closer than this to the image border are not detected.
        fitted_on: where the values come from (free text).
    """

    jitter_px: tuple[float, ...] = _per_joint(6.0)
    bias_px: tuple[float, ...] = _per_joint(0.0)
    miss_rate: tuple[float, ...] = _per_joint(0.05)
    false_rate: tuple[float, ...] = _per_joint(0.2)
    true_score_mean: tuple[float, ...] = _per_joint(0.7)
    reference_depth_mm: float = 3500.0
    jitter_depth_exponent: float = 0.0
    person_miss_rate: float = 0.02
    outlier_rate: float = 0.05
    outlier_scale: float = 4.0
    false_near_fraction: float = 0.5
    false_near_sigma_px: float = 60.0
    false_person_rate: float = 0.1
    false_person_joint_rate: float = 0.6
    false_person_min_depth_mm: float = 2000.0
    false_person_max_depth_mm: float = 8000.0
    true_score_concentration: float = 8.0
    false_score_mean: float = 0.4
    false_score_concentration: float = 6.0
    occlusion_torso_radius_mm: float = 150.0
    occlusion_head_radius_mm: float = 100.0
    occlusion_limb_radius_mm: float = 60.0
    occlusion_depth_margin_mm: float = 200.0
    occlusion_miss_rate: float = 0.3
    occlusion_jitter_scale: float = 2.0
    occlusion_score_scale: float = 0.7
    truncation_margin_px: float = 0.0
    fitted_on: str = field(default="")

    def __post_init__(self) -> None:
        for name, (low, high, per_joint) in _RANGES.items():
            value = getattr(self, name)
            if per_joint:
                if isinstance(value, str) or not isinstance(value, Sequence | np.ndarray):
                    raise NoiseModelError(
                        f"field {name!r} = {value!r}, expected {NUM_JOINTS} numbers "
                        f"(one per {JOINTS} joint)"
                    )
                values = tuple(_as_float(v, name) for v in value)
                if len(values) != NUM_JOINTS:
                    raise NoiseModelError(
                        f"field {name!r} has {len(values)} values, expected {NUM_JOINTS} "
                        f"(one per {JOINTS} joint)"
                    )
                object.__setattr__(self, name, values)
            else:
                values = (_as_float(value, name),)
                object.__setattr__(self, name, values[0])
            for k, v in enumerate(values):
                where = f"field {name!r}" + (f"[{k}] ({_SKELETON.joints[k]})" if per_joint else "")
                strict = name in _OPEN
                if not math.isfinite(v):
                    raise NoiseModelError(f"{where} = {v}, expected a finite number")
                if low is not None and (v < low or (strict and v == low)):
                    raise NoiseModelError(
                        f"{where} = {v}, expected {'>' if strict else '>='} {low}"
                    )
                if high is not None and (v > high or (strict and v == high)):
                    raise NoiseModelError(
                        f"{where} = {v}, expected {'<' if strict else '<='} {high}"
                    )
        if self.false_person_max_depth_mm < self.false_person_min_depth_mm:
            raise NoiseModelError(
                f"field 'false_person_max_depth_mm' = {self.false_person_max_depth_mm} is below "
                f"'false_person_min_depth_mm' = {self.false_person_min_depth_mm}"
            )
        if not isinstance(self.fitted_on, str):
            raise NoiseModelError(f"field 'fitted_on' = {self.fitted_on!r}, expected a string")

    # --- plain-value round trips ----------------------------------------------------------
    def to_dict(self) -> dict:
        """The fields as plain values (lists for the per-joint ones), for YAML / Hydra."""
        return {
            f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
            for f in dataclasses.fields(self)
        }

    @classmethod
    def from_dict(cls, d: Mapping, *, source: str = "noise model") -> DetectionNoiseModel:
        """A model from plain values; missing fields keep the (generic) field defaults.

        Raises :class:`NoiseModelError` naming ``source`` and the field for an unknown key or
        a bad value.
        """
        if not isinstance(d, Mapping):
            raise NoiseModelError(f"{source}: expected a mapping of fields, got {type(d).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(str(k) for k in d if k not in known)
        if unknown:
            raise NoiseModelError(
                f"{source}: unknown field(s) {', '.join(map(repr, unknown))}; known: "
                f"{', '.join(sorted(known))}"
            )
        try:
            return cls(**{str(k): v for k, v in d.items()})
        except NoiseModelError as err:
            raise NoiseModelError(f"{source}: {err}") from None

    @classmethod
    def load(cls, path: str | os.PathLike) -> DetectionNoiseModel:
        """A model from a YAML file of :meth:`to_dict`'s schema (read through the readers'
        checks: a regular file of at most ``FILE_LIMITS["noise model"]``, aliases and
        nesting bounded; see :mod:`mvgnn.data.readers._common`)."""
        from mvgnn.data.readers._common import load_yaml
        from mvgnn.data.readers.errors import ReaderError

        path = Path(path)
        try:
            data = load_yaml(path, "noise model")
        except ReaderError as err:
            raise NoiseModelError(str(err)) from None
        return cls.from_dict(data if data is not None else {}, source=str(path))

    def save(self, path: str | os.PathLike, header: str = "") -> None:
        """Write :meth:`to_dict` as YAML (``header`` lines become comments)."""
        comments = "".join(f"# {line}\n" for line in header.splitlines())
        text = yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None, width=100)
        Path(path).write_text(comments + text)

    @classmethod
    def default(cls) -> DetectionNoiseModel:
        """The parameters fitted to the real Shelf OpenPose detections (frames 0-149)."""
        return cls.load(DEFAULT_NOISE_MODEL_PATH)

    def replace(self, **changes) -> DetectionNoiseModel:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


def _as_float(value, name: str) -> float:
    if isinstance(value, bool):
        raise NoiseModelError(f"field {name!r} = {value!r}, expected a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise NoiseModelError(f"field {name!r} = {value!r}, expected a number") from None


# --- geometry helpers ---------------------------------------------------------------------


def _segment_radii(model: DetectionNoiseModel) -> np.ndarray:
    radius = {
        "torso": model.occlusion_torso_radius_mm,
        "head": model.occlusion_head_radius_mm,
        "limb": model.occlusion_limb_radius_mm,
    }
    return np.array([radius[k] for k in _SEGMENT_KIND])


def occlusion_mask(
    pixels: np.ndarray,
    depth: np.ndarray,
    focal_px: np.ndarray,
    model: DetectionNoiseModel | None = None,
) -> np.ndarray:
    """Which joints lie inside the projected body of another person nearer the camera.

    Args:
        pixels: ``[V, P, 15, 2]`` projected canonical15 joints (px).
        depth: ``[V, P, 15]`` their depths in each camera (mm).
        focal_px: ``[V]`` focal length of each view (px).
        model: supplies the capsule radii and the depth margin (generic defaults if None).

    Returns:
        ``[V, P, 15]`` bool: joint ``j`` of person ``p`` is within ``radius * focal / depth``
        px of a limb/torso/head segment of a person ``q != p`` whose segment (mean of its
        ends' depths) is nearer than the joint's depth minus the margin.
    """
    model = DetectionNoiseModel() if model is None else model
    V, P, J = depth.shape
    if P < 2:
        return np.zeros((V, P, J), dtype=bool)
    a_idx, b_idx = (np.array(i) for i in zip(*_SEGMENTS, strict=True))
    a, b = pixels[:, :, a_idx], pixels[:, :, b_idx]  # [V, P, S, 2]
    seg_depth = (depth[:, :, a_idx] + depth[:, :, b_idx]) / 2  # [V, P, S]
    seg_valid = (depth[:, :, a_idx] > _MIN_DEPTH_MM) & (depth[:, :, b_idx] > _MIN_DEPTH_MM)
    radius = _segment_radii(model) * focal_px[:, None, None] / np.maximum(seg_depth, 1.0)
    # Point-to-segment distances, x and y apart (fewer temporaries than [..., 2] arrays):
    # axes [V, P (joint owner), J, Q (occluder), S].
    ax, ay = a[..., 0][:, None, None], a[..., 1][:, None, None]
    abx, aby = (b[..., 0] - a[..., 0])[:, None, None], (b[..., 1] - a[..., 1])[:, None, None]
    length2 = np.maximum(abx * abx + aby * aby, 1e-9)
    qx = pixels[..., 0][:, :, :, None, None]
    qy = pixels[..., 1][:, :, :, None, None]
    dx, dy = qx - ax, qy - ay
    t = np.clip((dx * abx + dy * aby) / length2, 0.0, 1.0)
    dx -= t * abx
    dy -= t * aby
    inside = dx * dx + dy * dy < (radius * radius)[:, None, None]
    nearer = seg_depth[:, None, None] < depth[:, :, :, None, None] - model.occlusion_depth_margin_mm
    other = ~np.eye(P, dtype=bool)[None, :, None, :, None]
    occluded = inside & nearer & seg_valid[:, None, None] & other
    return occluded.any(axis=(-1, -2))


def _image_mask(pixels: np.ndarray, sizes: np.ndarray, margin: float) -> np.ndarray:
    """``pixels [V, ..., 2]`` inside the images ``sizes [V, 2]`` (pixel centres 0..W-1)."""
    shape = (sizes.shape[0],) + (1,) * (pixels.ndim - 2)
    w = sizes[:, 0].reshape(shape) - 1.0
    h = sizes[:, 1].reshape(shape) - 1.0
    x, y = pixels[..., 0], pixels[..., 1]
    return (x >= margin) & (x <= w - margin) & (y >= margin) & (y <= h - margin)


def _clip_to_image(pixels: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Clip ``pixels [n, 2]`` into images ``sizes [n, 2]``: detectors report in-image pixels."""
    return np.clip(pixels, 0.0, sizes - 1.0)


def _beta(rng: np.random.Generator, mean, concentration: float, size) -> np.ndarray:
    mean = np.asarray(mean, dtype=np.float64)
    return rng.beta(mean * concentration, (1.0 - mean) * concentration, size=size)


def _project_np(points: Tensor, cameras: Camera) -> tuple[np.ndarray, np.ndarray]:
    pixels, depth = project(points, cameras, return_depth=True)
    return pixels.detach().cpu().double().numpy(), depth.detach().cpu().double().numpy()


# --- synthesis ----------------------------------------------------------------------------


def synthesize_evidence(
    poses: Tensor,
    cameras: Camera,
    model: DetectionNoiseModel,
    generator: np.random.Generator,
    *,
    false_person_poses: Tensor | None = None,
    groups: bool = True,
) -> Evidence2D:
    """Draw one frame of 2D evidence that a detector like ``model`` would give.

    Args:
        poses: ``[P, 15, 3]`` canonical15 ground-truth poses (mm, world); ``P`` may be 0.
        cameras: the rig camera ``[V]``.
        model: the noise parameters.
        generator: all randomness comes from it (same state, same evidence).
        false_person_poses: ``[M, 15, 3]`` poses (mm, z up) to draw false persons from, e.g.
            pose-bank samples; default: the scene's own poses, or a standing template when
            the scene is empty.
        groups: also give each candidate its 2D person (``keypoint_group``, ``centre_group``)
            as an ideal 2D parse would (the real Shelf parse, :mod:`mvgnn.data.paf_parse`, is
            99.2 % pure): a true candidate's person, a false person's own id, ``-1`` for the
            scattered false candidates. Draws nothing from ``generator``.

    Returns:
        :class:`Evidence2D` with ``joints="canonical15"``; candidates grouped by view, then
        joint, in random order within a group; ``keypoint_person`` = the index into
        ``poses`` of the person a candidate comes from, ``-1`` for false ones; centres = the
        ``hip_centre`` candidates (``centre_person`` likewise).
    """
    poses = torch.as_tensor(poses)
    if poses.dim() != 3 or tuple(poses.shape[1:]) != (NUM_JOINTS, 3):
        raise ValueError(
            f"synthesize_evidence: poses has shape {tuple(poses.shape)}, expected "
            f"[P, {NUM_JOINTS}, 3] ({JOINTS}, mm)"
        )
    if cameras.K.dim() != 3:
        raise ValueError(
            f"synthesize_evidence: cameras has batch shape {tuple(cameras.batch_shape)}, "
            "expected a rig camera [V]"
        )
    if not isinstance(generator, np.random.Generator):
        raise TypeError(
            f"synthesize_evidence: generator is a {type(generator).__name__}, expected a "
            "numpy.random.Generator"
        )
    rng = generator
    V, P = int(cameras.K.shape[0]), int(poses.shape[0])
    sizes = cameras.image_size.cpu().double().numpy()
    focal = ((cameras.K[:, 0, 0] + cameras.K[:, 1, 1]) / 2).cpu().double().numpy()

    if P:
        pixels, depth = _project_np(poses.to(cameras.dtype).reshape(P * NUM_JOINTS, 3), cameras)
        pixels = pixels.reshape(V, P, NUM_JOINTS, 2)
        depth = depth.reshape(V, P, NUM_JOINTS)
    else:
        pixels = np.zeros((V, 0, NUM_JOINTS, 2))
        depth = np.zeros((V, 0, NUM_JOINTS))
    visible = (depth > _MIN_DEPTH_MM) & _image_mask(pixels, sizes, model.truncation_margin_px)

    parts = [_true_candidates(pixels, depth, visible, sizes, focal, model, rng)]
    parts.append(_false_candidates(pixels, visible, sizes, model, rng))
    if model.false_person_rate > 0:
        pool = false_person_poses if false_person_poses is not None else poses
        parts.append(_false_persons(pool, cameras, sizes, model, rng, first_group=P))
    xy, score, view, joint, person, group = (
        np.concatenate(col) for col in zip(*parts, strict=True)
    )

    # Shuffle first so that true candidates do not come before false ones in a group.
    order = rng.permutation(len(view))
    order = order[np.lexsort((joint[order], view[order]))]
    keypoints = torch.from_numpy(np.concatenate([xy[order], score[order, None]], axis=1))
    keypoints = keypoints.to(torch.float32)
    view_t = torch.from_numpy(view[order])
    joint_t = torch.from_numpy(joint[order])
    person_t = torch.from_numpy(person[order])
    group_t = torch.from_numpy(group[order]) if groups else None
    is_root = joint_t == ROOT
    return Evidence2D(
        keypoints=keypoints,
        keypoint_view=view_t,
        keypoint_joint=joint_t,
        centres=keypoints[is_root],
        centre_view=view_t[is_root],
        num_views=V,
        joints=JOINTS,
        keypoint_person=person_t,
        centre_person=person_t[is_root],
        keypoint_group=group_t,
        centre_group=None if group_t is None else group_t[is_root],
    )


def _jitter_sigma(depth: np.ndarray, joint: np.ndarray, model: DetectionNoiseModel, px=None):
    """``px[joint]`` (default ``jitter_px``) scaled to each joint's depth."""
    ratio = np.maximum(depth, _MIN_DEPTH_MM) / model.reference_depth_mm
    px = model.jitter_px if px is None else px
    return np.asarray(px)[joint] * ratio**model.jitter_depth_exponent


def _true_candidates(pixels, depth, visible, sizes, focal, model, rng):
    V, P, J = depth.shape
    occluded = occlusion_mask(pixels, depth, focal, model) & visible
    miss_u, lost_u, outlier_u = rng.random((3, V, P, J))
    detected = visible & (miss_u >= np.asarray(model.miss_rate))
    detected &= (rng.random((V, P)) >= model.person_miss_rate)[..., None]
    detected &= ~(occluded & (lost_u < model.occlusion_miss_rate))

    joint = np.broadcast_to(np.arange(J), (V, P, J))
    sigma = _jitter_sigma(depth, joint, model)
    sigma = sigma * np.where(outlier_u < model.outlier_rate, model.outlier_scale, 1.0)
    sigma = sigma * np.where(occluded, model.occlusion_jitter_scale, 1.0)
    noisy = pixels + rng.standard_normal((V, P, J, 2)) * sigma[..., None]
    if any(model.bias_px):
        bias = _jitter_sigma(depth, joint, model, model.bias_px)
        angle = rng.random((V, P, J)) * (2 * np.pi)
        noisy += np.stack([np.cos(angle), np.sin(angle)], axis=-1) * bias[..., None]
    score = _beta(rng, model.true_score_mean, model.true_score_concentration, (V, P, J))
    score = score * np.where(occluded, model.occlusion_score_scale, 1.0)

    v, p, j = np.nonzero(detected)
    xy = _clip_to_image(noisy[v, p, j], sizes[v])
    return xy, score[v, p, j], v, j, p, p


def _false_candidates(pixels, visible, sizes, model, rng):
    V, P, J = visible.shape
    counts = rng.poisson(np.broadcast_to(np.asarray(model.false_rate), (V, J)))
    cell = np.repeat(np.arange(V * J), counts.ravel())
    view, joint = cell // J, cell % J
    n = len(cell)
    # Near candidates copy a visible joint (any person, any type) of the same view.
    per_view = visible.reshape(V, P * J).sum(1)
    offsets = np.concatenate([[0], np.cumsum(per_view)[:-1]])
    flat_visible = pixels.reshape(V, P * J, 2)[visible.reshape(V, P * J)]
    near = (rng.random(n) < model.false_near_fraction) & (per_view[view] > 0)
    pick = offsets[view] + np.floor(rng.random(n) * per_view[view]).astype(np.int64)
    anchor = flat_visible[np.where(near, pick, 0)] if len(flat_visible) else np.zeros((n, 2))
    near_xy = anchor + rng.standard_normal((n, 2)) * model.false_near_sigma_px
    uniform_xy = rng.random((n, 2)) * (sizes[view] - 1.0)
    xy = _clip_to_image(np.where(near[:, None], near_xy, uniform_xy), sizes[view])
    score = _beta(rng, model.false_score_mean, model.false_score_concentration, n)
    return xy, score, view, joint, np.full(n, -1, dtype=np.int64), np.full(n, -1, dtype=np.int64)


def _false_persons(pool, cameras, sizes, model, rng, first_group: int):
    V = sizes.shape[0]
    view = np.repeat(np.arange(V), rng.poisson(model.false_person_rate, V))
    n = len(view)
    empty = (np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64))
    if n == 0:
        return (*empty, np.zeros(0, np.int64), np.zeros(0, np.int64))
    pool = torch.as_tensor(pool).detach().cpu().double().numpy()
    pool = _STANDING_TEMPLATE[None] if pool.shape[0] == 0 else pool
    shape = pool[rng.integers(0, len(pool), n)]
    shape = shape - shape[:, ROOT : ROOT + 1]
    yaw = rng.random(n) * 2 * np.pi
    cos, sin = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, y = shape[..., 0], shape[..., 1]
    shape = np.stack([cos * x - sin * y, sin * x + cos * y, shape[..., 2]], axis=-1)

    # The root at a random pixel and distance; distortion is ignored (the pixel is random).
    root_px = rng.random((n, 2)) * (sizes[view] - 1.0)
    distance = rng.uniform(model.false_person_min_depth_mm, model.false_person_max_depth_mm, n)
    K = cameras.K.detach().cpu().double().numpy()[view]
    R = cameras.R.detach().cpu().double().numpy()[view]
    t = cameras.t.detach().cpu().double().numpy()[view]
    ray = np.linalg.solve(K, np.concatenate([root_px, np.ones((n, 1))], axis=1)[..., None])[..., 0]
    ray *= (distance / np.linalg.norm(ray, axis=1))[:, None]
    root = np.einsum("nji,nj->ni", R, ray - t)  # R^T (x_cam - t)
    cams = cameras[torch.from_numpy(view)]
    points = torch.from_numpy(shape + root[:, None]).to(cams.dtype)  # [n, J, 3]
    pixels, depth = _project_np(points, cams)  # [n, J, 2], [n, J]

    J = NUM_JOINTS
    keep = (depth > _MIN_DEPTH_MM) & _image_mask(pixels, sizes[view], model.truncation_margin_px)
    keep &= rng.random((n, J)) < model.false_person_joint_rate
    joint = np.broadcast_to(np.arange(J), (n, J))
    sigma = _jitter_sigma(depth, joint, model)
    noisy = pixels + rng.standard_normal((n, J, 2)) * sigma[..., None]
    score = _beta(rng, model.true_score_mean, model.true_score_concentration, (n, J))
    f, j = np.nonzero(keep)
    xy = _clip_to_image(noisy[f, j], sizes[view[f]])
    # No ground-truth person; as a 2D person each false one is its own, numbered after the
    # scene's people.
    none = np.full(len(f), -1, dtype=np.int64)
    return xy, score[f, j], view[f], j, none, first_group + f


# --- real detections in canonical15 -------------------------------------------------------


def canonical15_candidates(joints: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """One view's BODY_25 candidates as canonical15 candidates, candidate by candidate.

    Args:
        joints: 25 arrays ``[n_j, 3]`` (x px, y px, score), e.g. ``OpenPoseFrame.joints``.

    Returns:
        ``(keypoints [K, 3], joint [K])``: the candidates of the BODY_25 joints of
        :data:`BODY25_TO_CANONICAL15_CANDIDATES`, grouped by canonical joint.
    """
    if len(joints) != 25:
        raise ValueError(
            f"canonical15_candidates: {len(joints)} joint arrays, expected 25 (BODY_25)"
        )
    chosen = [
        np.asarray(joints[b], dtype=np.float64).reshape(-1, 3)
        for b in BODY25_TO_CANONICAL15_CANDIDATES
    ]
    keypoints = np.concatenate(chosen, axis=0)
    joint = np.repeat(np.arange(NUM_JOINTS), [len(c) for c in chosen])
    return keypoints, joint
