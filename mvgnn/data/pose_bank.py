"""The pose bank: real 3D human poses for synthetic scenes, in ``canonical15``.

Image-free training (VoxelPose's recipe) places real 3D poses in a rig's space and renders
their 2D evidence. The poses come from the CMU Graphics Lab Motion Capture Database (ASF/AMC,
:func:`~mvgnn.data.readers.read_amc`) and optionally from Panoptic ground truth; the bank
shipped with the package (``mvgnn/assets/pose_bank.npz``, see ``mvgnn/assets/README.md``)
holds **CMU poses only** (Panoptic's terms are research-only, and its 20 frames are our
Panoptic evaluation poses).

Conventions of every pose in a bank (millimetres, world z up):

* joints: ``canonical15`` (:mod:`mvgnn.skeletons`), root = ``hip_centre`` (index 2);
* the root at ``x = y = 0``, its height kept;
* the floor at ``z = 0``, **per pose**: each pose is lowered or raised so that its lower
  ankle joint lies at ``z = 0``. Per pose rather than per clip because the bank stores
  poses, not trajectories, and the scene sampler puts each one on the scene's floor on its
  own: a per-clip floor would carry the clip's terrain into the scene (CMU 03_01/03_02 walk
  over raised terrain: their lower ankle climbs up to 370 / 270 mm above the clip's lowest,
  so a per-clip floor would float those poses up to ~0.4 m above a flat floor). The
  price: the flight phase of a jump is set down on the floor. ``z = 0`` is the ankle-joint
  plane; the real sole lies ~80 mm lower (CMU 02's stance ankles: 77-83 mm above the mocap
  floor), and joints other than the ankles may go slightly below it (a hand on the floor);
* the orientation is kept (the sampler rotates about the vertical through the root).

Near-duplicates (consecutive 120 fps frames, repeated walk cycles) are dropped greedily in a
fixed order (sources sorted, then frames): a pose is dropped when its root-aligned MPJPE
(3D root alignment, mean over the 15 joints) to a pose already kept is at most
:data:`DEDUP_MM`. Each pose keeps its provenance (``"cmu:02_01:frame 120"``: AMC frame
number; ``"panoptic:160906_band1:frame 168:body 0"``).

``experiments/build_pose_bank.py`` rebuilds the shipped file from the raw clips
(deterministically; :func:`save_pose_bank` writes fixed zip timestamps) and prints its
statistics.
"""

from __future__ import annotations

import io
import json
import os
import re
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mvgnn.assets import ASSETS_DIR
from mvgnn.skeletons import get_mapping, get_skeleton

__all__ = [
    "CMU_ACKNOWLEDGEMENT",
    "CMU_MOCAP_DIR",
    "DEDUP_MM",
    "JOINTS",
    "PANOPTIC_MIN_CONFIDENCE",
    "PANOPTIC_POSES_DIR",
    "SHIPPED_POSE_BANK",
    "PoseBank",
    "PoseBankError",
    "bone_lengths",
    "build_pose_bank",
    "cmu_clip_names",
    "cmu_clip_poses",
    "deduplicate",
    "load_pose_bank",
    "normalise_poses",
    "panoptic_poses",
    "root_aligned_mpjpe",
    "save_pose_bank",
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
_ANKLES = list(_SKELETON.indices(("left_ankle", "right_ankle")))
_CLIP_NAME = re.compile(r"^(\d+)_(\d+)$")
# A zip entry's timestamp would otherwise be "now": fixed, so a rebuild is byte-identical.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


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


# --- measures --------------------------------------------------------------------------------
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


# --- building ------------------------------------------------------------------------------
def normalise_poses(poses: np.ndarray) -> np.ndarray:
    """Bank conventions for z-up ``poses [N, 15, 3]`` (mm): root moved to ``x = y = 0``,
    each pose shifted vertically so that its lower ankle is at ``z = 0``; float64."""
    p = np.array(poses, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (_SKELETON.num_joints, 3):
        raise PoseBankError(f"normalise_poses: shape {p.shape}, expected [N, 15, 3]")
    p[..., :2] -= p[:, _ROOT : _ROOT + 1, :2]
    p[..., 2] -= p[:, _ANKLES, 2].min(axis=1, keepdims=True)
    return p


def deduplicate(
    poses: np.ndarray, threshold_mm: float = DEDUP_MM, *, kept: np.ndarray | None = None
) -> np.ndarray:
    """Indices ``[M]`` (increasing) of the poses ``[N, 15, 3]`` kept by greedy
    deduplication in the given order: a pose is kept unless its root-aligned MPJPE to a
    pose kept before it is ``<= threshold_mm``. Every kept pair is therefore further apart
    than ``threshold_mm``.

    Args:
        kept: ``[K, 15, 3]`` poses already kept (e.g. an existing bank, to extend it): the
            greedy pass starts from them.
    """
    aligned = np.asarray(poses, dtype=np.float64)
    aligned = aligned - aligned[:, _ROOT : _ROOT + 1]
    prior = np.zeros((0, *aligned.shape[1:])) if kept is None else np.asarray(kept, np.float64)
    prior = prior - prior[:, _ROOT : _ROOT + 1]
    buffer = np.concatenate([prior, np.empty_like(aligned)])
    k = len(prior)
    indices: list[int] = []
    for i, pose in enumerate(aligned):
        if k:
            # Frames come at 120 fps: most are close to the last pose kept, a cheap first test.
            if _mpjpe_to(buffer[k - 1 : k], pose)[0] <= threshold_mm:
                continue
            if _mpjpe_to(buffer[:k], pose).min() <= threshold_mm:
                continue
        buffer[k] = pose
        k += 1
        indices.append(i)
    return np.asarray(indices, dtype=np.int64)


def _mpjpe_to(kept: np.ndarray, pose: np.ndarray) -> np.ndarray:
    diff = kept - pose
    return np.sqrt((diff * diff).sum(-1)).mean(-1)


def cmu_clip_names(root: str | os.PathLike | None = None) -> list[str]:
    """The CMU clips under the data root (``"02_01"``, ...), sorted by subject and number."""
    from mvgnn.paths import require_data

    folder = require_data(CMU_MOCAP_DIR, root)
    names = [p.stem for p in folder.glob("*/*.amc") if _CLIP_NAME.match(p.stem)]
    return sorted(names, key=lambda n: tuple(int(x) for x in n.split("_")))


def _cmu_paths(name: str, root) -> tuple[Path, Path]:
    from mvgnn.paths import require_data

    match = _CLIP_NAME.match(name)
    if not match:
        raise PoseBankError(f"CMU clip {name!r}: expected '<subject>_<trial>', e.g. '02_01'")
    subject = match.group(1)
    folder = require_data(Path(CMU_MOCAP_DIR) / subject, root)
    return folder / f"{subject}.asf", folder / f"{name}.amc"


def cmu_clip_poses(
    name: str, root: str | os.PathLike | None = None
) -> tuple[np.ndarray, list[str]]:
    """All frames of CMU clip ``name`` (``"02_01"``) as normalised poses ``[F, 15, 3]``
    (float64 mm, see :func:`normalise_poses`) and their sources."""
    from mvgnn.data.readers import read_amc, read_asf

    asf, amc = _cmu_paths(name, root)
    clip = read_amc(amc, read_asf(asf)).z_up()
    poses = get_mapping("cmu_asf31_to_canonical15")(clip.positions)
    sources = [f"cmu:{name}:frame {int(f)}" for f in clip.frame_numbers]
    return normalise_poses(poses), sources


def panoptic_poses(
    root: str | os.PathLike | None = None, *, min_confidence: float = PANOPTIC_MIN_CONFIDENCE
) -> tuple[np.ndarray, list[str]]:
    """The Panoptic ground-truth bodies (``PANOPTIC_POSES_DIR``, z up) as normalised poses
    ``[P, 15, 3]`` and sources; a body missing any joint the mapping uses (confidence below
    ``min_confidence``) is left out. **Not for the shipped bank** (research-only terms, and
    these are the Panoptic evaluation poses)."""
    from mvgnn.data.readers import read_panoptic_poses
    from mvgnn.paths import require_data

    folder = require_data(PANOPTIC_POSES_DIR, root)
    session = folder.parent.name
    panoptic = get_skeleton("panoptic19")
    # The canonical joints come from the shoulders, ears, hips and limb joints of panoptic19.
    used = list(panoptic.indices(("left_ear", "right_ear", *_SKELETON.joints[3:])))
    poses, sources = [], []
    for path in sorted(folder.glob("body3DScene_*.json")):
        frame = int(path.stem.rsplit("_", 1)[1])
        bodies = read_panoptic_poses(path, z_up=True)
        for body_id, joints, conf in zip(bodies.ids, bodies.joints, bodies.confidence, strict=True):
            if (conf[used] >= min_confidence).all():
                poses.append(get_mapping("panoptic19_to_canonical15")(joints))
                sources.append(f"panoptic:{session}:frame {frame}:body {int(body_id)}")
    if not poses:
        return np.zeros((0, _SKELETON.num_joints, 3)), []
    return normalise_poses(np.stack(poses)), sources


def build_pose_bank(
    clips: Sequence[str] | None = None,
    *,
    root: str | os.PathLike | None = None,
    with_panoptic: bool = False,
    threshold_mm: float = DEDUP_MM,
) -> PoseBank:
    """Build a bank from the raw data under ``root`` (:func:`mvgnn.paths.data_root`).

    Args:
        clips: CMU clip names (``"02_01"``), taken in sorted order; all clips found if None.
            Deduplication is greedy in that order, so the rows of a prefix of the clips are
            the rows those clips have in a bank of all of them.
        root: the data root; ``$MVGNN_DATA`` or ``../shared/data`` if None.
        with_panoptic: also add the Panoptic ground-truth bodies (after the CMU poses). Such
            a bank must not be shipped (see the module docstring).
        threshold_mm: the deduplication radius (root-aligned MPJPE).

    ``metadata["sources"]`` records, per clip, the poses read and the poses kept.
    """
    names = cmu_clip_names(root) if clips is None else list(clips)
    names = sorted(dict.fromkeys(names), key=lambda n: tuple(int(x) for x in n.split("_")))
    all_poses, all_sources, groups = [], [], []
    for name in names:
        poses, sources = cmu_clip_poses(name, root)
        all_poses.append(poses)
        all_sources += sources
        groups.append((f"cmu:{name}", len(poses)))
    if with_panoptic:
        poses, sources = panoptic_poses(root)
        all_poses.append(poses)
        all_sources += sources
        groups.append(("panoptic", len(poses)))
    if not all_poses:
        raise PoseBankError("build_pose_bank: no clips given")
    poses = np.concatenate(all_poses)
    keep = deduplicate(poses, threshold_mm)
    bounds = np.cumsum([0] + [n for _, n in groups])
    counts = {
        group: {"poses": int(n), "kept": int(((keep >= lo) & (keep < hi)).sum())}
        for (group, n), lo, hi in zip(groups, bounds[:-1], bounds[1:], strict=True)
    }
    metadata = {
        "format_version": FORMAT_VERSION,
        "joints": JOINTS,
        "units": "mm",
        "conventions": "z up; per pose: lower ankle at z = 0, root (hip_centre) at x = y = 0; "
        "orientation kept",
        "dedup": f"greedy in source order, drop root-aligned MPJPE <= {threshold_mm:g} mm",
        "dedup_mm": float(threshold_mm),
        "sources": counts,
        "licence": "CMU Graphics Lab Motion Capture Database terms: free for research and "
        "products, not to be resold. " + CMU_ACKNOWLEDGEMENT,
    }
    if with_panoptic:
        metadata["licence"] += " Panoptic Studio poses: research use only; not for shipping."
    return PoseBank(poses[keep].astype(np.float32), [all_sources[i] for i in keep], metadata)


# --- files ---------------------------------------------------------------------------------
def save_pose_bank(bank: PoseBank, path: str | os.PathLike) -> Path:
    """Write ``bank`` as a compressed ``.npz`` (``poses``, ``sources``, ``joints``,
    ``metadata`` as JSON) that ``np.load(..., allow_pickle=False)`` reads; the same bank
    gives the same bytes (fixed zip timestamps)."""
    path = Path(path)
    arrays = {
        "poses": bank.poses,
        "sources": np.asarray(bank.sources, dtype=np.str_),
        "joints": np.asarray(bank.joints),
        "metadata": np.asarray(json.dumps(bank.metadata, sort_keys=True)),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for key, value in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, value, allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, buffer.getvalue(), compresslevel=9)
    return path


def _check_unpacked_size(f, path) -> None:
    """Raise ``ReaderError`` if the members of the ``.npz`` ``f`` unpack to more than
    ``FILE_LIMITS["pose bank"]`` bytes, or one's ``.npy`` header declares an array larger
    than the member (numpy allocates the declared shape first). A file that is no zip is
    left to ``np.load``."""
    from mvgnn.data.readers._common import FILE_LIMITS, read_npy_header, size_text
    from mvgnn.data.readers.errors import ReaderError

    try:
        archive = zipfile.ZipFile(f)
    except zipfile.BadZipFile:
        return
    with archive:
        members = archive.infolist()
        unpacked = sum(m.file_size for m in members)
        limit = FILE_LIMITS["pose bank"]
        if unpacked > limit:
            raise ReaderError(
                f"{path}: unpacks to {size_text(unpacked)}, over the "
                f"{size_text(limit)} limit for a pose bank (FILE_LIMITS['pose bank'] "
                "in mvgnn.data.readers._common)"
            )
        for member in members:
            if member.filename.endswith(".npy"):
                with archive.open(member) as entry:
                    where = f"{path}: {member.filename}"
                    read_npy_header(entry, where, member.file_size, unreadable_ok=True)


def _scalar_string(value: np.ndarray, path, key: str) -> str:
    if value.ndim != 0 or value.dtype.kind != "U":
        raise PoseBankError(f"{path}: {key} is {value.dtype} {value.shape}, expected one string")
    return str(value[()])


def load_pose_bank(path: str | os.PathLike | None = None) -> PoseBank:
    """Read a bank written by :func:`save_pose_bank`; the shipped one if ``path`` is None.

    Raises:
        FileNotFoundError: the file does not exist.
        PoseBankError: a key is missing, or an array breaks the format or the conventions
            (the message names the file and the field).
    """
    path = SHIPPED_POSE_BANK if path is None else Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"{path}: no pose bank there (rebuild the shipped one with "
            f"experiments/build_pose_bank.py)"
        )
    from mvgnn.data.readers import _common  # here: the readers import torch
    from mvgnn.data.readers.errors import ReaderError

    try:
        with _common.open_user_file(path, "pose bank") as f:
            _check_unpacked_size(f, path)
            f.seek(0)
            with np.load(f, allow_pickle=False) as data:
                missing = [k for k in ("poses", "sources", "joints", "metadata") if k not in data]
                if missing:
                    raise PoseBankError(f"{path}: keys {missing} missing, expected a pose bank")
                poses = data["poses"]
                sources = data["sources"].tolist()
                joints = _scalar_string(data["joints"], path, "joints")
                metadata = json.loads(_scalar_string(data["metadata"], path, "metadata"))
    except ReaderError as err:
        raise PoseBankError(str(err)) from None
    except (OSError, zipfile.BadZipFile, ValueError, MemoryError, RecursionError) as err:
        if isinstance(err, PoseBankError):
            raise
        raise PoseBankError(f"{path}: not a readable pose bank ({err})") from None
    if joints != JOINTS:
        raise PoseBankError(f"{path}: joints {joints!r}, expected {JOINTS!r}")
    if poses.dtype != np.float32:
        raise PoseBankError(f"{path}: poses are {poses.dtype}, expected float32")
    if poses.ndim != 3 or poses.shape[1:] != (_SKELETON.num_joints, 3):
        raise PoseBankError(f"{path}: poses have shape {poses.shape}, expected [N, 15, 3]")
    if not isinstance(sources, list) or len(sources) != len(poses):
        raise PoseBankError(f"{path}: sources do not give one string per pose")
    try:
        return PoseBank(poses, sources, metadata)
    except PoseBankError as err:
        raise PoseBankError(f"{path}: {err}") from None
