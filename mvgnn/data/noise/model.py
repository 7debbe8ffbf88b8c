"""The parameters of a detector's noise: :class:`DetectionNoiseModel` (plain values, checked,
YAML-ready; the shipped default at :data:`DEFAULT_NOISE_MODEL_PATH`) and the joint set they
are given in (see :mod:`mvgnn.data.noise`).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from mvgnn.skeletons import get_skeleton

__all__ = [
    "DEFAULT_NOISE_MODEL_PATH",
    "ERROR_RATES",
    "JOINTS",
    "NOISE_PRESETS",
    "NUM_JOINTS",
    "ROOT",
    "DetectionNoiseModel",
    "NoiseModelError",
]

JOINTS = "canonical15"
_SKELETON = get_skeleton(JOINTS)
NUM_JOINTS = _SKELETON.num_joints
ROOT = _SKELETON.index("hip_centre")
DEFAULT_NOISE_MODEL_PATH = Path(__file__).resolve().parents[2] / "assets" / "noise_shelf.yaml"

# Joints nearer than this to the camera plane (mm) count as behind it.
_MIN_DEPTH_MM = 100.0


class NoiseModelError(ValueError):
    """Noise-model parameters that cannot be used; the message names the source and field."""


def _per_joint(value: float) -> tuple[float, ...]:
    return (float(value),) * NUM_JOINTS


_PROBABILITY = (0.0, 1.0)
# field -> (low, high, per_joint); bounds inclusive, None = unbounded.
_RANGES: dict[str, tuple[float | None, float | None, bool]] = {
    "jitter_px": (0.0, None, True),
    "bias_px": (0.0, None, True),
    "offset_mm": (0.0, None, True),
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
        offset_mm: ``[15]`` std (mm per axis) of a 3D offset of each person's joint, drawn
            once per frame and shared by every view: the part of a detector's error that the
            views agree on (on Shelf most of it: the real candidates' residual about their
            own triangulation is half their error to the ground truth), which triangulation
            cannot average away and epipolar matching does not see. The per-view errors
            (``jitter_px``, ``bias_px``) come on top.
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
    offset_mm: tuple[float, ...] = _per_joint(0.0)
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

    def scaled(self, level: float) -> DetectionNoiseModel:
        """The same detector made ``level`` times as bad: every position error
        (``jitter_px``, ``bias_px``, ``offset_mm``) and every error rate (:data:`ERROR_RATES`;
        probabilities capped at 1) times ``level``, and the occluded joints' extra jitter
        (``occlusion_jitter_scale - 1``) too. Scores, the false candidates' placement and
        the occluders' shapes stay. ``level`` 0 is a perfect detector (:data:`NOISE_PRESETS`
        ``zero``), 1 this one, 2 twice as noisy."""
        level = _as_float(level, "level")
        if not math.isfinite(level) or level < 0:
            raise NoiseModelError(f"noise level {level}, expected a finite number >= 0")
        changes: dict = {
            name: tuple(v * level for v in getattr(self, name))
            for name in ("jitter_px", "bias_px", "offset_mm")
        }
        for name in ERROR_RATES:
            high = _RANGES[name][1]
            value = getattr(self, name)
            if isinstance(value, tuple):
                changes[name] = tuple(_capped(v * level, high) for v in value)
            else:
                changes[name] = _capped(value * level, high)
        changes["occlusion_jitter_scale"] = 1.0 + (self.occlusion_jitter_scale - 1.0) * level
        return self.replace(**changes)


#: The fields :meth:`DetectionNoiseModel.scaled` scales as error rates.
ERROR_RATES = (
    "miss_rate",
    "false_rate",
    "person_miss_rate",
    "outlier_rate",
    "false_person_rate",
    "occlusion_miss_rate",
)

#: Named detectors, as changes to the shipped default (fitted to Shelf): ``zero``, a perfect
#: one (every pixel error and error rate 0, occluded joints as sharp as the others: the
#: default scaled by 0); ``clean``, a good one (1.5 px jitter on every joint, few misses and
#: false candidates).
NOISE_PRESETS: dict[str, dict] = {
    "zero": {"level": 0.0},
    "clean": {
        "jitter_px": [1.5] * NUM_JOINTS,
        "bias_px": [0.0] * NUM_JOINTS,
        "offset_mm": [0.0] * NUM_JOINTS,
        "miss_rate": [0.01] * NUM_JOINTS,
        "false_rate": [0.01] * NUM_JOINTS,
        "person_miss_rate": 0.005,
        "false_person_rate": 0.02,
        "outlier_rate": 0.01,
    },
}


def _capped(value: float, high: float | None) -> float:
    return value if high is None else min(value, high)


def _as_float(value, name: str) -> float:
    if isinstance(value, bool):
        raise NoiseModelError(f"field {name!r} = {value!r}, expected a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise NoiseModelError(f"field {name!r} = {value!r}, expected a number") from None
