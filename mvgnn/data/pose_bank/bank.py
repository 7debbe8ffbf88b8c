"""A pose bank in memory (:class:`PoseBank`, its conventions checked; :class:`PoseBankError`),
the bank's constants and the measures of its poses (:func:`root_aligned_mpjpe`,
:func:`bone_lengths`, :func:`standing_height`); the conventions: see
:mod:`mvgnn.data.pose_bank`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mvgnn.assets import ASSETS_DIR
from mvgnn.skeletons import get_skeleton

__all__ = [
    "CMU_ACKNOWLEDGEMENT",
    "CMU_MOCAP_DIR",
    "DEDUP_MM",
    "FORMAT_VERSION",
    "JOINTS",
    "PANOPTIC_MIN_CONFIDENCE",
    "PANOPTIC_POSES_DIR",
    "SHIPPED_POSE_BANK",
    "PoseBank",
    "PoseBankError",
    "bone_lengths",
    "root_aligned_mpjpe",
    "standing_height",
]

JOINTS = "canonical15"
#: Drop a pose within this root-aligned MPJPE (mm) of a pose already kept.
DEDUP_MM = 50.0
#: Panoptic joints below this confidence count as missing (-1 = not reconstructed).
PANOPTIC_MIN_CONFIDENCE = 0.1
SHIPPED_POSE_BANK = ASSETS_DIR / "pose_bank.npz"
#: Data-root-relative folders of the raw sources (see ``shared/data/README.md``).
CMU_MOCAP_DIR = "motion/CMU_mocap_asfamc"
PANOPTIC_POSES_DIR = "panoptic/160906_band1/hdPose3d_stage1_coco19"
CMU_ACKNOWLEDGEMENT = (
    "The data used in this project was obtained from mocap.cs.cmu.edu. "
    "The database was created with funding from NSF EIA-0196217."
)
FORMAT_VERSION = 1

_SKELETON = get_skeleton(JOINTS)
_ROOT = _SKELETON.index("hip_centre")


class PoseBankError(ValueError):
    """A pose bank file or array that does not follow the bank's format or conventions."""


@dataclass(frozen=True)
class PoseBank:
    """Real 3D poses for synthetic scenes.

    Attributes:
        poses: ``[N, 15, 3]`` float32 mm, ``canonical15``, z up, each pose's lower ankle at
            ``z = 0``, root (``hip_centre``) at ``x = y = 0``; read-only.
        sources: ``N`` provenance strings, e.g. ``"cmu:02_01:frame 120"``.
        metadata: how the bank was built (clips, counts per clip before / after
            deduplication, threshold, licence); plain JSON values.
        joints: the skeleton name, always ``"canonical15"``.
    """

    poses: np.ndarray
    sources: list[str]
    metadata: dict = field(default_factory=dict)
    joints: str = JOINTS

    def __post_init__(self) -> None:
        poses = np.asarray(self.poses)
        if self.joints != JOINTS:
            raise PoseBankError(f"PoseBank: joints {self.joints!r}, expected {JOINTS!r}")
        if poses.ndim != 3 or poses.shape[1:] != (_SKELETON.num_joints, 3):
            raise PoseBankError(
                f"PoseBank: poses have shape {poses.shape}, expected [N, {_SKELETON.num_joints}, 3]"
            )
        if not np.isfinite(poses).all():
            raise PoseBankError("PoseBank: poses hold NaN or infinite values")
        if len(self.sources) != len(poses):
            raise PoseBankError(
                f"PoseBank: {len(self.sources)} sources for {len(poses)} poses, expected one each"
            )
        poses = np.array(poses, dtype=np.float32)  # a private copy: callers cannot alias it
        poses.flags.writeable = False
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "sources", [str(s) for s in self.sources])

    def __len__(self) -> int:
        return len(self.poses)

    def sample_indices(self, generator: np.random.Generator, n: int) -> np.ndarray:
        """``[n]`` int64 indices drawn uniformly with replacement (for provenance)."""
        if len(self) == 0:
            raise PoseBankError("PoseBank.sample: the bank is empty")
        if n < 0:
            raise ValueError(f"PoseBank.sample: n = {n}, expected >= 0")
        return generator.integers(0, len(self), size=n, dtype=np.int64)

    def sample(self, generator: np.random.Generator, n: int) -> np.ndarray:
        """``n`` poses ``[n, 15, 3]`` float32 mm (a new, writable array), drawn uniformly
        with replacement; the same generator state gives the same poses."""
        return self.poses[self.sample_indices(generator, n)]

    def subset(self, indices) -> PoseBank:
        """The poses at ``indices`` (an index array or a boolean mask ``[N]``)."""
        index = np.asarray(indices)
        index = np.flatnonzero(index) if index.dtype == bool else index.astype(np.int64)
        return PoseBank(self.poses[index], [self.sources[i] for i in index], dict(self.metadata))


def root_aligned_mpjpe(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """MPJPE (mm) after 3D root alignment between ``a [..., 15, 3]`` and ``b [..., 15, 3]``
    (broadcast): the mean over joints of ``|(a_j - a_root) - (b_j - b_root)|``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    diff = (a - a[..., _ROOT : _ROOT + 1, :]) - (b - b[..., _ROOT : _ROOT + 1, :])
    return np.sqrt((diff * diff).sum(-1)).mean(-1)


def bone_lengths(poses: np.ndarray) -> np.ndarray:
    """``[..., L]`` lengths (mm) of the ``canonical15`` limbs (``get_skeleton(
    "canonical15").limbs`` order) of ``poses [..., 15, 3]``."""
    poses = np.asarray(poses, dtype=np.float64)
    a, b = (list(x) for x in zip(*_SKELETON.limbs, strict=True))
    return np.linalg.norm(poses[..., a, :] - poses[..., b, :], axis=-1)


def standing_height(poses: np.ndarray) -> np.ndarray:
    """``[...]`` the head-centre height (mm) each pose of ``poses [..., 15, 3]`` would have
    standing straight: leg (ankle-knee-hip, mean of both sides) + trunk (hip centre to
    shoulder centre) + neck (shoulder centre to head centre). A pose-independent size: the
    stature is ~150-200 mm more (head centre to crown, ankle joint to sole)."""
    p = np.asarray(poses, dtype=np.float64)

    def dist(a: str, b: str) -> np.ndarray:
        return np.linalg.norm(
            p[..., _SKELETON.index(a), :] - p[..., _SKELETON.index(b), :], axis=-1
        )

    legs = [
        dist(f"{s}_ankle", f"{s}_knee") + dist(f"{s}_knee", f"{s}_hip") for s in ("left", "right")
    ]
    return (
        (legs[0] + legs[1]) / 2
        + dist("hip_centre", "shoulder_centre")
        + dist("shoulder_centre", "head_centre")
    )
