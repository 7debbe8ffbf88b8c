"""What every picture shares: the person colours (person ``k`` has :func:`person_colour`
``(k)`` everywhere, the ground truth :data:`TRUTH_COLOUR`), the checks of the inputs, the
limbs of a pose worth drawing and the atomic PNG write (a temporary file beside the target,
moved onto it)."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np

from mvgnn.skeletons import SkeletonError, get_skeleton

__all__ = ["PERSON_COLOURS", "TRUTH_COLOUR", "person_colour"]

#: matplotlib's qualitative ``tab10`` colours, written out so that no matplotlib import is
#: needed to name them; person ``k`` gets ``PERSON_COLOURS[k % 10]``.
PERSON_COLOURS: tuple[str, ...] = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
TRUTH_COLOUR = "#000000"

_DPI = 100


def person_colour(k: int) -> str:
    """The colour of person ``k`` (hex), the same in :func:`plot_scene` and :func:`plot_views`."""
    return PERSON_COLOURS[int(k) % len(PERSON_COLOURS)]


# --- input checks ------------------------------------------------------------------------------
def checked_skeleton(name, func: str, argument: str):
    try:
        return get_skeleton(name)
    except SkeletonError as err:
        raise ValueError(f"{func}: {argument} {name!r} is not a skeleton ({err})") from None


def checked_array(value, func: str, argument: str) -> np.ndarray:
    """A float64 numpy copy of a torch tensor, numpy array or nested sequence."""
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    try:
        return np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{func}: {argument} is not numeric ({err})") from None


def checked_poses(value, num_joints: int, func: str, argument: str, joints: str) -> np.ndarray:
    """``[P, J, 3]`` float64 (``P`` may be 0) with ``J`` the skeleton's joint count."""
    poses = checked_array(value, func, argument)
    if poses.ndim != 3 or poses.shape[-1] != 3:
        raise ValueError(
            f"{func}: {argument} has shape {poses.shape}, expected [P, {num_joints}, 3] (mm)"
        )
    if poses.shape[0] and poses.shape[1] != num_joints:
        raise ValueError(
            f"{func}: {argument} has {poses.shape[1]} joints, expected the {num_joints} of "
            f"{joints!r}: shape [P, {num_joints}, 3]"
        )
    return poses


def checked_vector3(value, func: str, argument: str) -> np.ndarray:
    vector = checked_array(value, func, argument)
    if vector.shape != (3,) or not np.isfinite(vector).all():
        raise ValueError(f"{func}: {argument} must be 3 finite numbers (mm), got {vector.tolist()}")
    return vector


# --- writing -----------------------------------------------------------------------------------
def save_png(figure, path: Path) -> Path:
    """Render ``figure`` to PNG at ``path`` atomically (temporary file + ``os.replace``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(figure)
    path.parent.mkdir(parents=True, exist_ok=True)
    # A unique name beside the target: os.replace is atomic within one file system, and
    # opening it "x" (unlike mkstemp's 0600) gives the PNG the user's usual permissions.
    temporary = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        with open(temporary, "xb") as handle:
            figure.savefig(handle, format="png", dpi=_DPI)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return path


def png_target(path, func: str) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"{func}: path must be a file path, got {type(path).__name__}")
    target = Path(path)
    if target.is_dir():
        raise ValueError(f"{func}: path {str(target)!r} is a folder, expected a .png file path")
    return target


def limb_segments(pose: np.ndarray, limbs) -> list[np.ndarray]:
    """The ``[2, D]`` segments of the limbs whose two joints are both finite."""
    finite = np.isfinite(pose).all(axis=-1)
    return [pose[[a, b]] for a, b in limbs if finite[a] and finite[b]]
