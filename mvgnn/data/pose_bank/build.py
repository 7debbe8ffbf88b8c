"""Building a pose bank from the raw sources: the bank's conventions applied
(:func:`normalise_poses`), near-duplicates dropped (:func:`deduplicate`), the CMU clips and the
Panoptic bodies read (:func:`cmu_clip_poses`, :func:`panoptic_poses`), and
:func:`build_pose_bank`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mvgnn.data.pose_bank.bank import (
    _ROOT,
    _SKELETON,
    CMU_ACKNOWLEDGEMENT,
    CMU_MOCAP_DIR,
    DEDUP_MM,
    FORMAT_VERSION,
    JOINTS,
    PANOPTIC_MIN_CONFIDENCE,
    PANOPTIC_POSES_DIR,
    PoseBank,
    PoseBankError,
)
from mvgnn.skeletons import get_mapping, get_skeleton

__all__ = [
    "build_pose_bank",
    "cmu_clip_names",
    "cmu_clip_poses",
    "deduplicate",
    "normalise_poses",
    "panoptic_poses",
]

_ANKLES = list(_SKELETON.indices(("left_ankle", "right_ankle")))
_CLIP_NAME = re.compile(r"^(\d+)_(\d+)$")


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
