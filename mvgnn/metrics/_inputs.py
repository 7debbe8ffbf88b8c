"""The checks of the metrics' per-frame inputs (poses ``[N, J, 3]``, ground truth as an array or
a dict id -> ``[J, 3]``, scores) and the per-joint errors, shared by :mod:`~mvgnn.metrics.voxelpose`
and :mod:`~mvgnn.metrics.pcp`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np


def _points(value, what: str, joints: int | None = None) -> np.ndarray:
    """``value`` as float64 ``[N, J, 3]``; ValueError naming ``what`` otherwise."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0 and arr.ndim < 3:  # [] or [0, 3]: nobody
        arr = arr.reshape(0, joints or 0, 3)
    if arr.ndim != 3 or arr.shape[-1] != 3 or (joints is not None and arr.shape[1] != joints):
        expected = f"[N, {joints if joints is not None else 'J'}, 3]"
        raise ValueError(f"{what}: shape {arr.shape}, expected {expected}")
    return arr


def _gt_frame(value, what: str) -> tuple[list[int], np.ndarray]:
    """(person ids, ``[G, J, 3]``) from an array (ids = rows) or a dict id -> ``[J, 3]``."""
    if isinstance(value, Mapping):
        ids = [int(k) for k in value]
        if not ids:
            return [], np.zeros((0, 0, 3))
        return ids, _points([np.asarray(v, dtype=np.float64) for v in value.values()], what)
    arr = _points(value, what)
    return list(range(len(arr))), arr


def _scores(value, count: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (count,):
        raise ValueError(f"{what}: {arr.size} scores for {count} predictions")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what}: scores must be finite")
    return arr


def _same_length(*named: tuple[str, Sequence]) -> int:
    lengths = {name: len(seq) for name, seq in named if seq is not None}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"frame counts differ: {lengths}")
    return next(iter(lengths.values()))


def _missing_as_nan(poses: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(poses), poses, np.nan)


def _joint_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Euclidean errors ``[..., J]`` (mm); a missing (non-finite) predicted joint is infinitely
    wrong, so it never matches and never scores."""
    dist = np.linalg.norm(_missing_as_nan(pred) - gt, axis=-1)
    return np.where(np.isnan(dist), np.inf, dist)
